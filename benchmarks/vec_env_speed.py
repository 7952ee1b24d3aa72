"""Rollout scaling of PriorSAC: environment steps per second with 1 and 2 ``SubprocVecEnv`` workers (docs/scaling.md).

Each worker process runs ``SkillEnvWrapper(Monitor(kitchen))`` with a random, paper-sized library (8 skills, z_dim 5,
LSTM 128, max length 30), the learner runs PriorSAC with its defaults (one update per decision per env, updates
overlapped with the skills). Both settings are timed after their warm-up (``learning_starts``) in interleaved rounds
and the medians reported, so that a shared machine's changing load hits both alike; the 1-minute load average before
and after is printed with them, because these numbers mean little without it.

Usage::

    python benchmarks/vec_env_speed.py [--steps 3000] [--rounds 3] [--workers 1,2] [--env toy]

The last line printed is one JSON object with every number.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv
from throughput import learner_sps  # benchmarks/ is on sys.path when a script there runs

import sb3_extract
from sb3_extract.algos import PriorSAC
from sb3_extract.wrapper import SkillEnvWrapper

KITCHEN = sb3_extract.KITCHEN_TARGET_ENV_ID


def _make_inner(env_id: str) -> Any:
    import gymnasium as gym

    if env_id == "toy":
        from sb3_extract.testing import PointGoalEnv

        return gym.wrappers.TimeLimit(PointGoalEnv(max_steps=10_000), 280)
    return gym.make(env_id)


def learner(env_id: str, library: str, n_envs: int, seed: int) -> PriorSAC:
    # sb3_extract is imported in the workers by the env id (kitchen) or by _make_inner (toy)
    env = make_vec_env(lambda: _make_inner(env_id), n_envs=n_envs, seed=seed, wrapper_class=SkillEnvWrapper,  # type: ignore[arg-type]
                       wrapper_kwargs={"library": library, "gamma": 0.99}, vec_env_cls=SubprocVecEnv,
                       vec_env_kwargs={"start_method": "fork"})
    return PriorSAC("SkillPolicy", env, seed=seed, device="cpu")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default=KITCHEN, help=f"gymnasium env id, or 'toy' (default {KITCHEN})")
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps per setting (all rounds)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved measurement rounds (medians reported)")
    parser.add_argument("--workers", default="1,2", help="SubprocVecEnv sizes to compare")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)
    sizes = [int(n) for n in args.workers.split(",")]

    from throughput import paper_sized_library  # benchmarks/throughput.py: the same random library

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        inner = _make_inner(args.env)
        library = str(paper_sized_library(inner, args.seed).save(Path(tmp) / "library"))
        inner.close()
        models = {n: learner(args.env, library, n, args.seed) for n in sizes}
        for model in models.values():  # warm-up (learning_starts) untimed: the timed part is the steady state
            model.learn(model.learning_starts + 300)
        rounds: dict[int, list[float]] = {n: [] for n in sizes}
        for i in range(args.rounds):
            for n, model in models.items():
                rounds[n].append(learner_sps(model, args.steps // args.rounds))
            print(f"round {i}: " + ", ".join(f"{n} workers {values[-1]:.1f}" for n, values in rounds.items()))
        for model in models.values():
            model.env.close()
    result = {
        "env": args.env,
        "env_steps_per_s": {str(n): round(statistics.median(values), 1) for n, values in rounds.items()},
        "rounds": {str(n): [round(v, 1) for v in values] for n, values in rounds.items()},
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "cpus": os.cpu_count(),
        "torch_threads": 1,
        "torch": th.__version__,
        "machine": platform.processor() or platform.machine(),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
