"""Online throughput of PriorSAC (issue 2, "Speed"): a measurement, not a timed test.

On one machine, in one run, in environment steps per second:

(a) ``raw_env_sps``: the inner env stepped with random actions (no learning);
(b) ``prior_sac_sps``: ``PriorSAC.learn`` through ``SkillEnvWrapper`` (decoder + policy + one update per decision);
(c) ``sac_sps``: SB3 ``SAC("MlpPolicy")`` on the flat env (one update per env step).

Targets: (b) >= 0.85 (a) and (b) >= 3 (c). (b) and (c) are timed after their warm-up (``learning_starts``), so the
numbers are the steady state with updates. The library is random-initialised with the paper's sizes (8 skills,
z_dim 5, LSTM 128, 4-layer priors of 128, max length 30) unless ``--library`` gives a trained one; the mean skill
length ``tau`` is reported because (b) depends on it.

Usage::

    python benchmarks/throughput.py [--env sb3_extract/KitchenMKBL-v0 | --env toy] [--steps 3000] [--sac-steps 300]
        [--library PATH] [--threads 2] [--device cpu]

The last line printed is one JSON object with every number.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC

import sb3_extract  # noqa: F401  (registers the kitchen env id)
from sb3_extract.algos import PriorSAC
from sb3_extract.envs.wrapper import SkillEnvWrapper
from sb3_extract.library import SkillLibrary
from sb3_extract.nets import obs_spec_from_space
from sb3_extract.skill_model import SkillModel, SkillModelConfig
from sb3_extract.testing import PointGoalEnv

KITCHEN = sb3_extract.KITCHEN_TARGET_ENV_ID


def make_env(env_id: str) -> gym.Env:
    if env_id == "toy":
        return gym.wrappers.TimeLimit(PointGoalEnv(max_steps=10_000), 280)
    return gym.make(env_id)


def paper_sized_library(env: gym.Env, seed: int) -> SkillLibrary:
    th.manual_seed(seed)
    assert isinstance(env.action_space, gym.spaces.Box)
    config = SkillModelConfig(
        action_dim=int(np.prod(env.action_space.shape)), obs_spec=obs_spec_from_space(env.observation_space)
    )
    return SkillLibrary(SkillModel(config), env.action_space.low, env.action_space.high)


def raw_env_sps(env_id: str, steps: int, seed: int) -> float:
    env = make_env(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def timed_learn(model: Any, warmup: int, steps: int) -> tuple[float, int]:
    """Learn ``warmup`` steps untimed (warm-up, first updates), then ``steps`` timed: env steps/s and steps done."""
    model.learn(warmup)
    before = model.num_timesteps
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - start
    return (model.num_timesteps - before) / elapsed, model.num_timesteps - before


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default=KITCHEN, help=f"gymnasium env id, or 'toy' (default {KITCHEN})")
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps for raw env and PriorSAC")
    parser.add_argument("--sac-steps", type=int, default=300, help="timed env steps for SB3 SAC (slow)")
    parser.add_argument("--library", default=None, help="a trained skill library (default: random, paper-sized)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    env_id = args.env
    try:
        make_env(env_id).close()
    except (ImportError, gym.error.Error) as error:
        print(f"cannot make {env_id} ({error}); falling back to the toy env")
        env_id = "toy"

    raw = raw_env_sps(env_id, args.steps, args.seed)
    print(f"(a) raw env: {raw:.1f} steps/s")

    inner = make_env(env_id)
    library = SkillLibrary.load(args.library) if args.library else paper_sized_library(inner, args.seed)
    skill_env = SkillEnvWrapper(inner, library, gamma=0.99)
    prior_sac = PriorSAC("SkillPolicy", skill_env, seed=args.seed, device=args.device)  # default settings
    prior_sps, prior_steps = timed_learn(prior_sac, prior_sac.learning_starts + 10 * library.max_skill_len, args.steps)
    mean_tau = float(np.mean(prior_sac._skill_len_buffer))
    print(f"(b) PriorSAC: {prior_sps:.1f} env steps/s over {prior_steps} steps (mean skill length {mean_tau:.1f})")

    sac = SAC("MlpPolicy", make_env(env_id), seed=args.seed, device=args.device)  # default settings
    sac_sps, sac_steps = timed_learn(sac, sac.learning_starts + 50, args.sac_steps)
    print(f"(c) SB3 SAC: {sac_sps:.1f} env steps/s over {sac_steps} steps")

    result = {
        "env": env_id,
        "raw_env_sps": round(raw, 1),
        "prior_sac_sps": round(prior_sps, 1),
        "sac_sps": round(sac_sps, 1),
        "prior_sac_over_raw": round(prior_sps / raw, 3),
        "prior_sac_over_sac": round(prior_sps / sac_sps, 2),
        "mean_skill_length": round(mean_tau, 2),
        "library": args.library or "random, paper-sized",
        "threads": args.threads,
        "device": args.device,
        "torch": th.__version__,
        "machine": platform.processor() or platform.machine(),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
