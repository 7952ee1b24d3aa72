"""robosuite adapter speed and scripted-expert success rates (issue [libero]): a measurement, not a timed test.

1. Steps/s of :class:`sb3_extract.envs.robosuite_env.RobosuiteEnv` (Lift, OSC_POSE, random actions) for
   ``state`` observations, ``image + state`` (agentview 84x84, 2 stacked frames) with the fast render settings, and
   the same with robosuite's default render quality. Wall-clock and CPU time per step are both reported: the
   machine may be shared, and CPU time is what the env itself costs.
2. Success rate and mean length of the scripted Lift, Stack and PickPlaceCan experts over ``--episodes`` seeds,
   without and with the action noise that :func:`sb3_extract.envs.robosuite_data.generate_demos` uses (0.05).

Usage::

    MUJOCO_GL=egl python benchmarks/robosuite_speed.py [--steps 300] [--episodes 50] [--skip-experts]
        [--skip-speed] [--tasks Lift Stack PickPlaceCan]

The last line printed is one JSON object with every number.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def env_speed(obs_keys: tuple[str, ...], steps: int, fast_render: bool = True) -> dict[str, float]:
    from sb3_extract.envs.robosuite_env import RobosuiteEnv

    t0 = time.perf_counter()
    env = RobosuiteEnv("Lift", obs_keys=obs_keys, seed=0, fast_render=fast_render, language_embedding=np.zeros(384))
    make_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(10):  # warm-up (numba compiles robosuite's controller on first use)
        env.step(rng.uniform(-1, 1, 7))
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, 7))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    t0 = time.perf_counter()
    for seed in range(5):
        env.reset(seed=seed)
    reset_s = (time.perf_counter() - t0) / 5
    env.close()
    return {"steps_per_s": steps / wall, "cpu_ms_per_step": 1e3 * cpu / steps, "make_s": make_s, "reset_s": reset_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--skip-experts", action="store_true")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--tasks", nargs="+", default=["Lift", "Stack", "PickPlaceCan"])
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    results: dict[str, object] = {}
    speed_runs = (
        ("state", ("state",), True),
        ("image_state_fast_render", ("image", "state"), True),
        ("image_state_language_fast_render", ("image", "state", "language"), True),
        ("image_state_default_render", ("image", "state"), False),
    )
    for name, keys, fast in () if args.skip_speed else speed_runs:
        results[name] = env_speed(keys, args.steps if name == "state" else max(args.steps // 3, 30), fast)
        print(name, json.dumps(results[name]), flush=True)
    if not args.skip_experts:
        from sb3_extract.envs.experts.robosuite_experts import ExpertConfig, success_rate

        budgets = {"Lift": 150, "Stack": 300, "PickPlaceCan": 300}
        for task, max_steps in ((t, budgets[t]) for t in args.tasks):
            for noise in (0.0, 0.05):
                rate, length = success_rate(
                    task, args.episodes, seed=1000, max_steps=max_steps, config=ExpertConfig(noise=noise)
                )
                key = f"expert_{task}_noise{noise}"
                results[key] = {"success_rate": rate, "mean_steps": length, "episodes": args.episodes}
                print(key, json.dumps(results[key]), flush=True)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
