"""Online throughput of PriorSAC (issue 2, "Speed"): a measurement, not a timed test.

On one machine, in one run, in environment steps per second:

(a) ``raw_env_sps``: the inner env stepped with random actions (no learning);
(b) ``prior_sac_sps``: ``PriorSAC.learn`` through ``SkillEnvWrapper`` (decoder + policy + one update per decision);
(c) ``sac_sps``: SB3 ``SAC("MlpPolicy")`` on the flat env (one update per env step).

Also reported: ``prior_sac_sequential_sps``, PriorSAC with ``overlap_updates=False`` (updates between skills), and
``skill_execution_overhead_ms``: the wrapper's milliseconds per env step outside the inner env (decoder included),
beside ``inner_env_step_ms``, the env's own under these skills' actions (different libraries drive the arm into
different contacts, so the simulator's time per step differs between them).

Targets: (b) >= 0.85 (a) and (b) >= 3 (c). (b) and (c) are timed after their warm-up (``learning_starts``), so the
numbers are the steady state with updates. The three are measured in interleaved rounds and the medians reported
(ratios: the median of the per-round ratios), so that a shared machine's changing load hits all of them alike.
The library is random-initialised with the paper's sizes (8 skills, z_dim 5, LSTM 128, 4-layer priors of 128,
max length 30) unless ``--library`` gives a trained one; the mean skill length ``tau`` is reported because (b)
depends on it.

Usage::

    python benchmarks/throughput.py [--env sb3_extract/KitchenMKBL-v0 | --env toy] [--steps 3000] [--sac-steps 300]
        [--rounds 5] [--library PATH | --decoder closed_loop] [--threads 1] [--device cpu] [--net-arch 256,256 --arg-layer 1]
        [--per-skill-args | --single-sample]

``--net-arch`` / ``--arg-layer`` set PriorSAC's critics (default: its own, the authors' 5 x 256 with the argument at
the input; ``256,256`` with ``--arg-layer 1`` is the 0.1 critic). PriorSAC's default evaluates the critics at one
sampled skill's argument for all heads (``per_skill_args=False``, the paper's single sample; ``--single-sample`` says so
explicitly); ``--per-skill-args`` evaluates every head at its own skill's argument, which costs K passes of the layers
after the argument.

The last line printed is one JSON object with every number.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC

import sb3_extract  # noqa: F401  (registers the kitchen env id)
from sb3_extract.algos import PriorSAC
from sb3_extract.library import SkillLibrary
from sb3_extract.nets import obs_spec_from_space
from sb3_extract.skill_model import SkillModel, SkillModelConfig
from sb3_extract.testing import PointGoalEnv
from sb3_extract.wrapper import SkillEnvWrapper

KITCHEN = sb3_extract.KITCHEN_TARGET_ENV_ID


def make_env(env_id: str) -> gym.Env:
    if env_id == "toy":
        return gym.wrappers.TimeLimit(PointGoalEnv(max_steps=10_000), 280)
    return gym.make(env_id)


def paper_sized_library(env: gym.Env, seed: int, decoder: str = "open_loop") -> SkillLibrary:
    th.manual_seed(seed)
    assert isinstance(env.action_space, gym.spaces.Box)
    config = SkillModelConfig(
        action_dim=int(np.prod(env.action_space.shape)), obs_spec=obs_spec_from_space(env.observation_space), decoder=decoder
    )
    return SkillLibrary(SkillModel(config), env.action_space.low, env.action_space.high)


class RawEnv:
    """The inner env stepped with random actions, timed in chunks."""

    def __init__(self, env_id: str, seed: int) -> None:
        self.env = make_env(env_id)
        self.env.reset(seed=seed)
        self.env.action_space.seed(seed)

    def sps(self, steps: int) -> float:
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = self.env.step(self.env.action_space.sample())
            if terminated or truncated:
                self.env.reset()
        return steps / (time.perf_counter() - start)


class TimedEnv(gym.Wrapper):
    """Counts the seconds spent in the inner env's ``step``."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seconds = 0.0

    def step(self, action: Any) -> Any:
        start = time.perf_counter()
        result = self.env.step(action)
        self.seconds += time.perf_counter() - start
        return result


def skill_execution_overhead(env_id: str, library: SkillLibrary, steps: int, seed: int) -> dict[str, float]:
    """Milliseconds per env step that ``SkillEnvWrapper`` spends outside the inner env (decoding, clipping, the
    closed-loop decoder's step), with random skill actions, and the inner env's own milliseconds per step. The skills'
    actions differ between libraries, and so does the simulator's time per step (contacts): this separates the
    decoder's cost from the physics'."""
    timed = TimedEnv(make_env(env_id))
    wrapper = SkillEnvWrapper(timed, library, gamma=0.99)
    wrapper.reset(seed=seed)
    wrapper.action_space.seed(seed)
    done_steps, start = 0, time.perf_counter()
    while done_steps < steps:
        _, _, terminated, truncated, info = wrapper.step(wrapper.action_space.sample())
        done_steps += info["skill_steps"]
        if terminated or truncated:
            wrapper.reset()
    total = time.perf_counter() - start
    return {"overhead_ms": 1000 * (total - timed.seconds) / done_steps, "inner_ms": 1000 * timed.seconds / done_steps}


def learner_sps(model: Any, steps: int) -> float:
    """Env steps/s of ``model.learn`` continued for ``steps`` more env steps."""
    before = model.num_timesteps
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return (model.num_timesteps - before) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default=KITCHEN, help=f"gymnasium env id, or 'toy' (default {KITCHEN})")
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps for raw env and PriorSAC (all rounds)")
    parser.add_argument("--sac-steps", type=int, default=300, help="timed env steps for SB3 SAC (slow; all rounds)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved measurement rounds (medians reported)")
    parser.add_argument("--library", default=None, help="a trained skill library (default: random, paper-sized)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: no oversubscription on a shared CPU)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decoder", default="open_loop", choices=["open_loop", "closed_loop"],
                        help="decoder of the random library (ignored with --library)")
    parser.add_argument("--net-arch", default=None, help="PriorSAC critic layers, e.g. 256,256 (default: PriorSAC's)")
    parser.add_argument("--arg-layer", type=int, default=0, help="critic layer where the argument joins (0: input)")
    arguments = parser.add_mutually_exclusive_group()
    arguments.add_argument("--per-skill-args", dest="per_skill_args", action="store_true", default=False,
                           help="PriorSAC(per_skill_args=True): every critic head at its own skill's argument")
    arguments.add_argument("--single-sample", dest="per_skill_args", action="store_false",
                           help="PriorSAC(per_skill_args=False), the default: one sampled skill's argument for all heads")
    args = parser.parse_args()
    policy_kwargs: dict[str, Any] = {"arg_layer": args.arg_layer}
    if args.net_arch:
        policy_kwargs["net_arch"] = [int(size) for size in args.net_arch.split(",")]
    th.set_num_threads(args.threads)

    env_id = args.env
    try:
        make_env(env_id).close()
    except (ImportError, gym.error.Error) as error:
        print(f"cannot make {env_id} ({error}); falling back to the toy env")
        env_id = "toy"

    raw_env = RawEnv(env_id, args.seed)
    inner = make_env(env_id)
    library = SkillLibrary.load(args.library) if args.library else paper_sized_library(inner, args.seed, args.decoder)
    per_skill_args = args.per_skill_args
    prior_sac = PriorSAC("SkillPolicy", SkillEnvWrapper(inner, library, gamma=0.99), seed=args.seed, device=args.device,
                         policy_kwargs=policy_kwargs, per_skill_args=per_skill_args)
    sac = SAC("MlpPolicy", make_env(env_id), seed=args.seed, device=args.device)  # both with default settings
    # for comparison: the updates between the skills instead of overlapped with them
    sequential = PriorSAC(
        "SkillPolicy", SkillEnvWrapper(make_env(env_id), library), seed=args.seed, device=args.device, overlap_updates=False,
        policy_kwargs=policy_kwargs, per_skill_args=per_skill_args,
    )
    # warm-up (learning_starts) untimed, so that the timed part is the steady state with updates
    for model in (prior_sac, sequential):
        model.learn(model.learning_starts + 10 * library.max_skill_len)
    sac.learn(sac.learning_starts + 50)

    # the machine may be shared: interleave the measurements in rounds and report medians
    rounds: dict[str, list[float]] = {"raw": [], "prior_sac": [], "sac": [], "prior_sac_sequential": []}
    for i in range(args.rounds):
        rounds["raw"].append(raw_env.sps(args.steps // args.rounds))
        rounds["prior_sac"].append(learner_sps(prior_sac, args.steps // args.rounds))
        rounds["sac"].append(learner_sps(sac, args.sac_steps // args.rounds))
        rounds["prior_sac_sequential"].append(learner_sps(sequential, args.steps // args.rounds))
        print(f"round {i}: " + ", ".join(f"{key} {values[-1]:.1f}" for key, values in rounds.items()))
    raw, prior_sps, sac_sps = (statistics.median(rounds[key]) for key in ("raw", "prior_sac", "sac"))
    ratio_raw = statistics.median(p / r for p, r in zip(rounds["prior_sac"], rounds["raw"], strict=True))
    ratio_sac = statistics.median(p / q for p, q in zip(rounds["prior_sac"], rounds["sac"], strict=True))
    mean_tau = float(np.mean(prior_sac._skill_len_buffer))
    execution = skill_execution_overhead(env_id, library, args.steps, args.seed)
    print(f"(a) raw env: {raw:.1f} steps/s")
    print(f"(b) PriorSAC: {prior_sps:.1f} env steps/s (mean skill length {mean_tau:.1f})")
    print(f"(c) SB3 SAC: {sac_sps:.1f} env steps/s")
    print(f"SkillEnvWrapper outside the env: {execution['overhead_ms']:.3f} ms per env step (the env itself under these "
          f"skills' actions: {execution['inner_ms']:.3f} ms)")

    result = {
        "env": env_id,
        "raw_env_sps": round(raw, 1),
        "prior_sac_sps": round(prior_sps, 1),
        "sac_sps": round(sac_sps, 1),
        "prior_sac_over_raw": round(ratio_raw, 3),
        "prior_sac_over_sac": round(ratio_sac, 2),
        "prior_sac_sequential_sps": round(statistics.median(rounds["prior_sac_sequential"]), 1),
        "rounds": {key: [round(v, 1) for v in values] for key, values in rounds.items()},
        "mean_skill_length": round(mean_tau, 2),
        "skill_execution_overhead_ms": round(execution["overhead_ms"], 3),
        "inner_env_step_ms": round(execution["inner_ms"], 3),
        "library": args.library or f"random, paper-sized, {args.decoder}",
        "decoder": library.config.decoder,
        "critic": {"net_arch": prior_sac.policy.net_arch, "arg_layer": prior_sac.policy.arg_layer},
        "per_skill_args": per_skill_args,
        "threads": args.threads,
        "device": args.device,
        "torch": th.__version__,
        "machine": platform.processor() or platform.machine(),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
