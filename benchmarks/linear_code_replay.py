#!/usr/bin/env python
"""Could any low-dimensional linear code of the data's action windows do the kitchen's subtasks? A ceiling for
open-loop skills that needs no trained model.

An open-loop skill executes a fixed 30-step action window decoded from a short argument ``z``. If even the best
*linear* ``d``-dimensional code of the data's own windows cannot finish a subtask from where the expert started it,
no decoder of a ``d``-dimensional argument is likely to; if it can and a trained library cannot, the limit is the
model (its training, capacity or grouping), not the data. Per subtask of the first ``--episodes`` dataset episodes:

- ``raw``: the recorded actions from the recorded start state (env reset with the episode's recorded seed, then the
  recorded simulator state restored, as ``skill_replay.py`` does): the data's own rate, ~1.0;
- ``pca d``: every 30-step window of the subtask (cut from where the subtask starts; the last one shorter, zero
  padded) replaced by its projection on the first ``d`` principal components of the windows at the same place
  (same subtask, same window index) in the *other* episodes (``--fit-episodes`` of them, after the replayed ones), so
  the code is fitted on held-out data as a library's decoder is. ``pca 0`` is the windows' mean: one fixed
  trajectory per subtask, what a skill that ignores its argument does. With ``--pool-windows`` one code per subtask
  over all its windows (a skill per subtask, its argument also saying which part of the subtask it does).

The grouping by subtask and window index is generous. With ``--extraction`` the windows are grouped as a library
groups them instead: every extracted segment cut into 30-step windows from its start, one code per skill over all
its windows (``pca 0``: one fixed trajectory per skill), and a subtask's plan is the stretch of the episode's coded
plan where the expert did it, as ``skill_replay.py --per-subtask`` builds its ``skills`` column from a library. The
gap between the two groupings is what the extraction's segments cost a decoder of that size; the gap between the
second and a library's ``skills`` column is what the library's training leaves::

    python benchmarks/linear_code_replay.py --dataset DATASET [--extraction EXTRACTION] [--episodes 40]
        [--fit-episodes 400] [--dims 0,5,10,20] [--pool-windows] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for _path in (REPO, REPO / "benchmarks"):  # the package from a checkout without an install; skill_replay.py beside it
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from skill_replay import _runs, episode_seeds  # noqa: E402  (the same stretches and replay seeds as its per-subtask replay)

#: window length: the skills' maximum length in the benchmark
WINDOW = 30


def subtask_stretches(subtask_labels: np.ndarray, n_actions: int) -> list[tuple[int, int, int]]:
    """Contiguous runs ``(begin, end, subtask)`` of the episode's non-negative subtask labels (one per action)."""
    return _runs(np.asarray(subtask_labels)[:n_actions])


def cut_windows(actions: np.ndarray, begin: int, end: int, window: int = WINDOW) -> list[np.ndarray]:
    """``actions[begin:end]`` cut into windows of ``window`` steps from ``begin``, each zero padded to ``window``."""
    out = []
    for start in range(begin, end, window):
        chunk = actions[start : min(start + window, end)]
        padded = np.zeros((window, actions.shape[1]), dtype=np.float64)
        padded[: len(chunk)] = chunk
        out.append(padded)
    return out


class WindowCodes:
    """Per group ``(subtask, window index)``, the mean and principal axes of the fitted windows (flattened)."""

    def __init__(self, groups: dict[tuple[int, int], list[np.ndarray]], max_dims: int) -> None:
        from sklearn.decomposition import PCA

        self.codes: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        for key, windows in groups.items():
            x = np.stack(windows).reshape(len(windows), -1)
            dims = min(max_dims, len(windows) - 1, x.shape[1])
            if dims < 1:
                self.codes[key] = (x.mean(0), np.zeros((0, x.shape[1])))
                continue
            pca = PCA(n_components=dims).fit(x)
            self.codes[key] = (pca.mean_, pca.components_)

    def project(self, key: tuple[int, int], window: np.ndarray, dims: int) -> np.ndarray | None:
        """The window's reconstruction from its first ``dims`` coordinates, or ``None`` for an unseen group."""
        if key not in self.codes:
            return None
        mean, axes = self.codes[key]
        axes = axes[:dims]
        flat = window.reshape(-1)
        recon = mean + (flat - mean) @ axes.T @ axes
        return recon.reshape(window.shape)


def part_index(window_index: int, parts: int | None) -> int:
    """The group index of the ``window_index``-th window of a stretch: itself (``parts=None``), or capped at
    ``parts - 1`` (``parts=1``: one group for every window)."""
    if parts is not None and parts < 1:
        raise ValueError(f"parts must be None or >= 1, got {parts}")
    return window_index if parts is None else min(window_index, parts - 1)


def coded_actions(codes: WindowCodes, actions: np.ndarray, begin: int, end: int, group: int, dims: int,
                  low: float = -1.0, high: float = 1.0, parts: int | None = None) -> np.ndarray | None:
    """``actions[begin:end]`` with every window (cut from ``begin``) replaced by its ``dims``-d reconstruction in group
    ``(group, part_index(window index, parts))``, clipped to the action bounds; ``None`` if a window's group was never
    fitted."""
    planned = []
    for k, window in enumerate(cut_windows(actions, begin, end)):
        recon = codes.project((group, part_index(k, parts)), window, dims)
        if recon is None:
            return None
        planned.append(recon[: min(WINDOW, end - begin - k * WINDOW)])
    return np.clip(np.concatenate(planned), low, high).astype(np.float32)


def _segments_by_episode(extraction_path: str, n_episodes: int) -> dict[int, list[tuple[int, int, int]]]:
    from sb3_extract.offline.extraction_io import load_extraction

    by_episode: dict[int, list[tuple[int, int, int]]] = defaultdict(list)
    for segment in load_extraction(extraction_path)[0].segments:
        by_episode[segment.trajectory].append((segment.start, segment.end, segment.skill))
    if len(by_episode) != n_episodes:
        raise ValueError(f"{extraction_path} labels {len(by_episode)} trajectories but the dataset has {n_episodes} "
                         "episodes: pass the extraction made from this dataset")
    return {index: sorted(segments) for index, segments in by_episode.items()}


def skill_coded_plan(codes: WindowCodes, actions: np.ndarray, segments: list[tuple[int, int, int]],
                     dims: int, parts: int = 1) -> np.ndarray | None:
    """The whole episode as the per-skill codes reconstruct it: each segment ``(start, end, skill)`` cut into windows
    from its start, each window coded in group ``(skill, part)``, ``part`` the window's index in its segment capped at
    ``parts - 1`` (``parts=1``: one code per skill; actions outside every segment are kept)."""
    planned = actions.astype(np.float32).copy()
    for start, end, skill in segments:
        coded = coded_actions(codes, actions, start, end, skill, dims, parts=parts)
        if coded is None:
            return None
        planned[start:end] = coded
    return planned


def evaluate(dataset_path: str, episodes: int, fit_episodes: int, dims: list[int], robot_noise: float,
             extraction_path: str | None = None, pool_windows: bool = False, segment_parts: int = 1) -> dict[str, Any]:
    """Fit the window codes on episodes ``[episodes, episodes + fit_episodes)`` and replay the subtasks of the first
    ``episodes`` episodes with the raw actions and with each code size of ``dims`` (grouped by subtask and window
    index, or by subtask alone with ``pool_windows``, or with ``extraction_path`` by extracted skill and, with
    ``segment_parts`` > 1, by the window's index in its segment capped at ``segment_parts - 1``)."""
    if segment_parts < 1:
        raise ValueError(f"--segment-parts must be >= 1, got {segment_parts}")
    from sb3_extract.envs.kitchen import ALL_SUBTASKS, KitchenTaskEnv, subtask_done
    from sb3_extract.envs.kitchen_data import load_kitchen_dataset

    if min(dims) < 0:
        raise ValueError(f"--dims must be >= 0, got {dims}")
    dataset = load_kitchen_dataset(dataset_path)
    if dataset.total_episodes <= episodes:
        raise ValueError(f"{dataset_path} has {dataset.total_episodes} episodes: fewer than --episodes {episodes} plus "
                         "the episodes to fit the codes on; pass a smaller --episodes")
    segments = None if extraction_path is None else _segments_by_episode(extraction_path, dataset.total_episodes)
    seeds = episode_seeds(dataset)
    replayed, groups = [], defaultdict(list)
    for index, episode in enumerate(dataset.iterate_episodes()):
        if index >= episodes + fit_episodes:
            break
        actions = np.asarray(episode.actions, dtype=np.float64)
        stretches = subtask_stretches(episode.infos["subtask"], len(actions))
        if index < episodes:
            replayed.append((index, actions, stretches, np.asarray(episode.infos["sim_state"])))
            continue
        if segments is None:
            for begin, end, subtask in stretches:
                for k, window in enumerate(cut_windows(actions, begin, end)):
                    groups[(subtask, 0 if pool_windows else k)].append(window)
        else:
            for start, end, skill in segments[index]:
                for k, window in enumerate(cut_windows(actions, start, end)):
                    groups[(skill, part_index(k, segment_parts))].append(window)
    codes = WindowCodes(groups, max(dims))

    envs: dict[str, Any] = {}
    tally: dict[str, dict[str, list[int]]] = defaultdict(lambda: defaultdict(list))

    def start(name: str, state: np.ndarray, seed: int) -> Any:
        if name not in envs:  # one env per subtask, reused: building a kitchen costs far more than a reset
            envs[name] = KitchenTaskEnv(tasks=[name], max_episode_steps=None, robot_noise_ratio=robot_noise)
        envs[name].reset(seed=seed)
        envs[name].set_sim_state(state)
        return envs[name]

    def run(name: str, state: np.ndarray, plan: np.ndarray, seed: int) -> int:
        env = start(name, state, seed)
        for action in plan:
            env.step(action)
        return int(subtask_done(env.data.qpos, name))

    try:
        for index, actions, stretches, states in replayed:
            if segments is not None:
                episode_plans = {d: skill_coded_plan(codes, actions, segments[index], d, segment_parts) for d in dims}
            for begin, end, subtask in stretches:
                name = ALL_SUBTASKS[subtask]
                if subtask_done(start(name, states[begin], 0).data.qpos, name):
                    continue  # already done where the expert started it
                seed = seeds[index] + begin
                tally[name]["raw"].append(run(name, states[begin], actions[begin:end].astype(np.float32), seed))
                for d in dims:
                    if segments is None:
                        plan = coded_actions(codes, actions, begin, end, subtask, d, parts=1 if pool_windows else None)
                    else:
                        plan = None if episode_plans[d] is None else episode_plans[d][begin:end]
                    if plan is not None:
                        tally[name][f"pca {d}"].append(run(name, states[begin], plan, seed))
    finally:
        for env in envs.values():
            env.close()
    per_subtask = {name: {"attempts": len(t["raw"]), **{key: float(np.mean(v)) for key, v in t.items()}}
                   for name, t in sorted(tally.items())}
    return {"dataset": dataset_path, "extraction": extraction_path, "episodes": episodes, "fit_episodes": fit_episodes,
            "pool_windows": pool_windows, "segment_parts": segment_parts, "dims": dims, "per_subtask": per_subtask}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", required=True, help="kitchen Minari dataset folder (sb3_extract.envs.kitchen_data)")
    parser.add_argument("--extraction", default=None,
                        help="group the windows by this extraction's skills (default: by subtask and window index)")
    parser.add_argument("--pool-windows", action="store_true",
                        help="one code per subtask over all its windows (default: one per subtask and window index)")
    parser.add_argument("--segment-parts", type=int, default=1,
                        help="with --extraction: one code per skill and window index in the segment, the index capped "
                             "at this minus 1 (default 1: one code per skill)")
    parser.add_argument("--episodes", type=int, default=40, help="episodes whose subtasks are replayed")
    parser.add_argument("--fit-episodes", type=int, default=400, help="episodes after those the codes are fitted on")
    parser.add_argument("--dims", default="0,5,10,20", help="comma-separated code sizes (0: the windows' mean)")
    parser.add_argument("--robot-noise", type=float, default=0.01, help="the kitchen's robot_noise_ratio")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    dims = [int(d) for d in args.dims.split(",")]
    result = evaluate(args.dataset, args.episodes, args.fit_episodes, dims, args.robot_noise, args.extraction,
                      args.pool_windows, args.segment_parts)
    keys = ["raw"] + [f"pca {d}" for d in dims]
    print(f"{'subtask':<15} {'attempts':>8} " + " ".join(f"{k:>7}" for k in keys))
    for name, row in result["per_subtask"].items():
        print(f"{name:<15} {row['attempts']:>8} " + " ".join(f"{row.get(k, float('nan')):>7.2f}" for k in keys))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
