"""Benchmark of the scripted kitchen world: expert success rates, dataset generation speed, rendering speed.

    python benchmarks/kitchen_experts.py --attempts 100 --chain-attempts 100

Prints one line per measurement and a JSON object as the last line:

- ``subtasks``: success rate of each subtask over ``--attempts`` perturbed starts (arm joints +-0.1 rad, kettle
  +-2 cm, dataset randomisation and action noise), 200 steps each;
- ``chains``: success rate (all four subtasks, in order, within 450 steps) of every order the dataset uses;
- ``oracle``: the expert on the target task ``sb3_extract/KitchenMKBL-v0`` (280 steps): mean return and success;
- ``generation_steps_per_s``: dataset generation on ``--workers`` processes (pool start included);
- ``render_fps``: 64x64 frames per second through ``KitchenPixelObservation``'s renderer vs a bare
  ``mujoco.Renderer`` on the model's default settings, same states.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing as mp  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _attempt(job: tuple) -> tuple:
    from sb3_extract.envs.experts import run_expert
    from sb3_extract.envs.kitchen import KitchenTaskEnv

    key, tasks, seed, max_steps, noise = job
    env = KitchenTaskEnv(tasks=tasks, max_episode_steps=max_steps)
    result = run_expert(env, tasks, seed=seed, max_steps=max_steps, perturb=True, variation=1.0, action_noise=noise)
    env.close()
    return key, result["success"], result["return"], result["steps"]


def _run_jobs(jobs: list, workers: int) -> dict:
    out: dict = {}
    with mp.get_context("spawn").Pool(workers) as pool:
        for key, success, ret, steps in pool.imap_unordered(_attempt, jobs, chunksize=4):
            out.setdefault(key, []).append((success, ret, steps))
    return out


def bench_experts(attempts: int, chain_attempts: int, workers: int, noise: float) -> dict:
    from sb3_extract.envs.kitchen import ALL_SUBTASKS, TARGET_TASKS
    from sb3_extract.envs.kitchen_data import DATASET_ORDERS, MAX_EPISODE_STEPS

    jobs = [(("subtask", t), (t,), 10_000 + s, 200, noise) for t in ALL_SUBTASKS for s in range(attempts)]
    jobs += [(("chain", o), o, 20_000 + s, MAX_EPISODE_STEPS, noise) for o in DATASET_ORDERS for s in range(chain_attempts)]
    jobs += [(("oracle", TARGET_TASKS), TARGET_TASKS, 30_000 + s, 280, 0.0) for s in range(chain_attempts)]
    start = time.time()
    results = _run_jobs(jobs, workers)
    summary: dict = {"subtasks": {}, "chains": {}, "seconds": time.time() - start}
    for (kind, what), rows in sorted(results.items(), key=lambda kv: str(kv[0])):
        success = float(np.mean([r[0] for r in rows]))
        steps = float(np.mean([r[2] for r in rows]))
        if kind == "subtask":
            summary["subtasks"][what] = {"success": success, "attempts": len(rows), "mean_steps": steps}
            print(f"subtask {what:15s} success {success:.3f} over {len(rows)} (mean {steps:.0f} steps)", flush=True)
        elif kind == "chain":
            name = " > ".join(what)
            summary["chains"][name] = {"success": success, "attempts": len(rows), "mean_steps": steps}
            print(f"chain {name:70s} success {success:.3f} over {len(rows)} (mean {steps:.0f} steps)", flush=True)
        else:
            ret = float(np.mean([r[1] for r in rows]))
            summary["oracle"] = {"mean_return": ret, "success": success, "episodes": len(rows), "mean_steps": steps}
            print(f"oracle on the target task: mean return {ret:.2f}, success {success:.3f} over {len(rows)}", flush=True)
    return summary


def bench_generation(episodes: int, workers: int) -> float:
    from sb3_extract.envs.kitchen_data import generate_kitchen_dataset

    with tempfile.TemporaryDirectory() as tmp:
        path = generate_kitchen_dataset(Path(tmp) / "kitchen", episodes=episodes, workers=workers)
        info = json.loads((path / "generation.json").read_text())
    rate = float(info["steps_per_second"])
    print(f"generation: {info['steps']} steps in {info['seconds']:.1f} s on {workers} workers = {rate:.0f} steps/s")
    return rate


def bench_render(frames: int) -> dict:
    import mujoco

    from sb3_extract.envs.kitchen import KitchenTaskEnv
    from sb3_extract.envs.pixels import KitchenRenderer, make_camera

    env = KitchenTaskEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    states = []
    for _ in range(frames):
        env.step(rng.uniform(-0.3, 0.3, 9))
        states.append(env.get_sim_state())
    bare_env = KitchenTaskEnv()  # untouched model settings
    data = mujoco.MjData(bare_env.model)
    bare = mujoco.Renderer(bare_env.model, height=64, width=64)
    camera = make_camera()
    n_bare = max(3, frames // 20)  # the default settings are slow
    start = time.time()
    for state in states[:n_bare]:
        mujoco.mj_setState(bare_env.model, data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(bare_env.model, data)
        bare.update_scene(data, camera=camera)
        bare.render()
    bare_fps = n_bare / (time.time() - start)
    bare.close()
    cheap = KitchenRenderer(env.model, 64, 64)
    data = mujoco.MjData(env.model)
    start = time.time()
    for state in states:
        mujoco.mj_setState(env.model, data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        cheap.render(data)
    wrapper_fps = frames / (time.time() - start)
    cheap.close()
    print(f"render 64x64: wrapper settings {wrapper_fps:.1f} frames/s, bare mujoco.Renderer {bare_fps:.2f} frames/s")
    return {"wrapper": wrapper_fps, "bare_renderer": bare_fps, "frames": frames, "bare_frames": n_bare}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--attempts", type=int, default=100, help="perturbed attempts per subtask")
    parser.add_argument("--chain-attempts", type=int, default=100, help="attempts per dataset order (and oracle)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--action-noise", type=float, default=0.03)
    parser.add_argument("--gen-episodes", type=int, default=16)
    parser.add_argument("--render-frames", type=int, default=200)
    args = parser.parse_args()
    summary = bench_experts(args.attempts, args.chain_attempts, args.workers, args.action_noise)
    summary["generation_steps_per_s"] = bench_generation(args.gen_episodes, args.workers)
    summary["render_fps"] = bench_render(args.render_frames)
    summary["args"] = vars(args)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
