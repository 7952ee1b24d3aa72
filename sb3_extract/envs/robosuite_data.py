"""Scripted robosuite demonstrations written in LIBERO's HDF5 layout (robomimic's, plus ``problem_info``).

The file this module writes, for ``N`` demos of lengths ``T_i``::

    data/                      attrs: problem_info (JSON with "language_instruction"), env_name, env_args (JSON),
                                      total (sum of T_i), sb3_extract_format
        demo_<i>/              attrs: num_samples = T_i, success
            actions            (T_i, 7) float32, OSC_POSE inputs in [-1, 1]
            states             (T_i, S) float64, flattened simulator state [time, qpos, qvel] before actions[t]
            rewards            (T_i,) float32, sparse: 1 at the step reaching success
            dones              (T_i,) uint8, 1 at the last step of a successful demo
            obs/<key>          (T_i, d_key) float32 for every robosuite observable in ``state_keys``
            obs/agentview_rgb  (T_i, H, W, 3) uint8, stored upside down as robosuite and LIBERO render it

so :func:`sb3_extract.offline.datasets.load_hdf5` reads it (flipping the frames upright) and the observations match
:class:`sb3_extract.envs.robosuite_env.RobosuiteEnv` step for step; :func:`load_robosuite_hdf5` passes the
``obs_keys`` in the env's order.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_extract.envs.experts.robosuite_experts import ExpertConfig, make_expert, run_episode
from sb3_extract.envs.robosuite_env import DEFAULT_STATE_KEYS, TASK_INSTRUCTIONS, RobosuiteEnv

FORMAT = "sb3_extract.robosuite_demos/1"
IMAGE_KEY = "agentview_rgb"


def generate_demos(
    path: str | os.PathLike,
    task: str = "Lift",
    n_demos: int = 10,
    seed: int = 0,
    images: bool = True,
    image_size: int = 84,
    camera: str = "agentview",
    state_keys: Sequence[str] = DEFAULT_STATE_KEYS,
    instruction: str | None = None,
    noise: float = 0.05,
    max_steps: int = 200,
    successful_only: bool = True,
    max_attempts: int | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """
    Roll out the scripted expert of ``task`` and write its demos to ``path`` (see the module docstring).

    :param path: output ``.hdf5`` file (written under a temporary name, then renamed)
    :param task: robosuite task with a scripted expert (``Lift``, ``Stack``, ``PickPlaceCan``)
    :param n_demos: number of demos to write
    :param seed: demo ``i``'s episode is reset with seed ``seed + attempt``
    :param images: also render and store ``obs/agentview_rgb``
    :param image_size: frame size
    :param camera: robosuite camera
    :param state_keys: robosuite observables stored under ``obs/`` (the env's ``"state"``)
    :param instruction: language instruction stored in ``problem_info`` (default: ``TASK_INSTRUCTIONS[task]``)
    :param noise: standard deviation of the expert's action noise
    :param max_steps: step budget of one demo
    :param successful_only: keep only demos that reach success
    :param max_attempts: give up after this many episodes (default ``3 * n_demos``)
    :param overwrite: replace an existing file
    :return: ``{"path", "n_demos", "attempts", "success_rate", "total_steps"}``
    :raises FileExistsError: if ``path`` exists and not ``overwrite``
    :raises RuntimeError: if fewer than ``n_demos`` successful demos came out of ``max_attempts`` episodes
    """
    import h5py

    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    if n_demos < 1:
        raise ValueError(f"n_demos must be >= 1, got {n_demos}")
    instruction = instruction if instruction is not None else TASK_INSTRUCTIONS.get(task, task)
    max_attempts = 3 * n_demos if max_attempts is None else int(max_attempts)
    obs_keys = ("image", "state") if images else ("state",)
    env = RobosuiteEnv(
        task, obs_keys=obs_keys, camera=camera, image_size=image_size, frame_stack=1, state_keys=state_keys, seed=seed
    )
    expert = make_expert(task, ExpertConfig(noise=noise), seed=seed)
    demos: list[dict[str, Any]] = []
    attempts = successes = 0
    try:
        while len(demos) < n_demos and attempts < max_attempts:
            result = run_episode(env, expert, seed=seed + attempts, max_steps=max_steps)
            attempts += 1
            successes += int(result["success"])
            if result["steps"] == 0 or (successful_only and not result["success"]):
                continue
            demos.append(result)
    finally:
        env.close()
    if len(demos) < n_demos:
        raise RuntimeError(
            f"Only {len(demos)} of {n_demos} {task} demos succeeded in {attempts} attempts; lower noise or raise max_attempts"
        )

    env_args = {
        "env_name": task,
        "type": "robosuite",
        "state_keys": list(state_keys),
        "camera": camera,
        "image_size": image_size,
        "controller": "OSC_POSE",
        "robot": "Panda",
        "action_low": env.action_low.tolist(),
        "action_high": env.action_high.tolist(),
    }
    problem_info = {
        "problem_name": f"robosuite_{task.lower()}",
        "domain_name": "robosuite",
        "language_instruction": instruction,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".hdf5.tmp", dir=path.parent)
    os.close(fd)
    total = 0
    try:
        with h5py.File(tmp, "w") as file:
            data = file.create_group("data")
            data.attrs["problem_info"] = json.dumps(problem_info)
            data.attrs["env_name"] = task
            data.attrs["env_args"] = json.dumps(env_args)
            data.attrs["sb3_extract_format"] = FORMAT
            # the env's action bounds, for loaders that look for them (robomimic and LIBERO files have none)
            data.attrs["action_low"] = env.action_low
            data.attrs["action_high"] = env.action_high
            for i, demo in enumerate(demos):
                steps = demo["steps"]
                group = data.create_group(f"demo_{i}")
                group.attrs["num_samples"] = steps
                group.attrs["success"] = bool(demo["success"])
                group.create_dataset("actions", data=demo["actions"])
                group.create_dataset("states", data=demo["states"])
                rewards = np.zeros(steps, dtype=np.float32)
                dones = np.zeros(steps, dtype=np.uint8)
                if demo["success"]:
                    rewards[-1], dones[-1] = 1.0, 1
                group.create_dataset("rewards", data=rewards)
                group.create_dataset("dones", data=dones)
                obs = group.create_group("obs")
                for key in state_keys:
                    obs.create_dataset(key, data=np.stack([np.asarray(r[key], np.float32).ravel() for r in demo["raw"]]))
                if images:
                    # robosuite's own (upside-down) frames, as LIBERO stores them
                    frames = np.stack([np.asarray(r[f"{camera}_image"], np.uint8) for r in demo["raw"]])
                    obs.create_dataset(IMAGE_KEY, data=frames, compression="gzip", compression_opts=4)
                total += steps
            data.attrs["total"] = total
        os.chmod(tmp, 0o644)  # mkstemp makes the file private; a dataset is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return {
        "path": str(path),
        "n_demos": len(demos),
        "attempts": attempts,
        "success_rate": successes / max(attempts, 1),
        "total_steps": total,
    }


def load_robosuite_hdf5(path: str | os.PathLike, load_images: bool = True) -> Any:
    """
    Load a file written by :func:`generate_demos` with the vector observation in the env's ``state_keys`` order and
    the env's action bounds.

    :return: a :class:`sb3_extract.offline.datasets.TrajectoryDataset`
    :raises ValueError: if the file does not say which ``state_keys`` it holds (not written by this module)
    """
    import h5py

    from sb3_extract.offline.datasets import load_hdf5

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No such HDF5 file: {path}")
    with h5py.File(path, "r") as file:
        raw = file["data"].attrs.get("env_args") if "data" in file else None
    try:
        env_args = json.loads(raw) if raw is not None else {}
        state_keys = env_args["state_keys"]
    except (TypeError, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(
            f"{path}: data.attrs['env_args'] has no 'state_keys'; use sb3_extract.offline.datasets.load_hdf5 with "
            "obs_keys=... for files not written by generate_demos"
        ) from exc
    dataset = load_hdf5(path, image_key=IMAGE_KEY, flip_images=True, obs_keys=state_keys, load_images=load_images)
    # the env's bounds, so that a library trained on these demos decodes into the env's action space
    if "action_low" in env_args and "action_high" in env_args:
        dataset.action_low = np.asarray(env_args["action_low"], dtype=np.float32)
        dataset.action_high = np.asarray(env_args["action_high"], dtype=np.float32)
    return dataset


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sb3_extract.envs.robosuite_data --task Lift --n-demos 50 --out data/lift.hdf5``"""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m sb3_extract.envs.robosuite_data",
        description="Write scripted robosuite demos in LIBERO's HDF5 layout (see the module docstring).",
    )
    parser.add_argument("--out", required=True, help="output .hdf5 file")
    parser.add_argument("--task", default="Lift", help="Lift, Stack or PickPlaceCan")
    parser.add_argument("--n-demos", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-images", action="store_true", help="skip the agentview frames (much faster)")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--instruction", default=None, help="language instruction (default: the task's)")
    parser.add_argument("--noise", type=float, default=0.05, help="std of the expert's action noise")
    parser.add_argument("--max-steps", type=int, default=200)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    info = generate_demos(
        args.out,
        task=args.task,
        n_demos=args.n_demos,
        seed=args.seed,
        images=not args.no_images,
        image_size=args.image_size,
        instruction=args.instruction,
        noise=args.noise,
        max_steps=args.max_steps,
        overwrite=args.overwrite,
    )
    print(
        f"{info['n_demos']} {args.task} demos ({info['total_steps']} steps; expert success "
        f"{info['success_rate']:.0%} over {info['attempts']} attempts) -> {info['path']}"
    )
    return 0


__all__ = ["FORMAT", "IMAGE_KEY", "generate_demos", "load_robosuite_hdf5", "main"]


if __name__ == "__main__":
    raise SystemExit(main())
