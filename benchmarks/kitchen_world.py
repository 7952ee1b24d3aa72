#!/usr/bin/env python
"""Measurements of the scripted kitchen world: the expert's pace on the target task and the dataset it makes.

    python benchmarks/kitchen_world.py oracle --seeds 100            # target order, 280 steps, seeds 30000..
    python benchmarks/kitchen_world.py subtasks --seeds 100          # each subtask alone, 200 steps, seeds 10000..
    python benchmarks/kitchen_world.py dataset --path DIR            # statistics of a generated dataset
    python benchmarks/kitchen_world.py dataset --path DIR --cluster-seeds 5   # ... and the median segment per K-means seed
    python benchmarks/kitchen_world.py episodes --episodes 200       # instrumented generation (retries, tails)

``oracle`` and ``subtasks`` run the expert as ``benchmarks/kitchen_experts.py`` does (perturbed starts, dataset
randomisation; the oracle without action noise, subtasks with 0.03) and also report, per plan phase, the share of
episodes in which the phase ran into its ``max_steps`` limit, the median step at which each subtask is first done and
the mean action change ``|a_t - a_{t-1}|``. ``--short-retreats`` / ``--held-handovers`` run the expert with a dataset's
handover settings (``--short-retreats 0.5 --held-handovers kettle=0.25``: ``configs/kitchen_kettle_held.yaml``'s
data). Only the expert's public attributes and ``_plan``/``_phase``/``_phase_steps`` are read, so the script measures
older versions of the expert too (``PYTHONPATH=<other checkout>``).

``dataset`` reads a Minari folder from ``sb3_extract.envs.kitchen_data`` and reports the episode length, completion
per order, the target's context (bottom-burner frames with the microwave open and the kettle moved; episodes doing
bottom burner -> light switch there), whether the target order occurs, the median segment of the default extraction
(state embedder, K=8) and the compressibility of 30-step action windows per skill: variance explained by 5 PCA
components and the drift per joint (``mean |sum_t (a_hat_t - a_t)|``) of that 5-d reconstruction.

Every command prints a JSON object as its last line (``--json FILE`` also writes it).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

WINDOW = 30
PCA_DIMS = 5


# ---------------------------------------------------------------------------------------------------- expert rollouts
def _phase_key(expert: Any) -> tuple | None:
    if expert.finished or not expert._plan or expert._phase >= len(expert._plan):
        return None
    return (expert.task_index, id(expert._plan), expert._phase)


def profile_episode(
    tasks: Sequence[str], seed: int, max_steps: int, noise: float, expert_kwargs: dict[str, Any] | None = None
) -> dict[str, Any]:
    """One expert episode (as ``run_expert``) with per-phase step-limit hits, first-done steps and action changes.

    ``expert_kwargs`` go to :class:`KitchenExpert` (e.g. ``short_retreats``, ``held_handovers``: the data's settings)."""
    from sb3_extract.envs.experts import KitchenExpert, perturb_start
    from sb3_extract.envs.kitchen import KitchenTaskEnv, subtask_done

    env = KitchenTaskEnv(tasks=tasks, max_episode_steps=max_steps)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    perturb_start(env, rng)
    expert = KitchenExpert(env, tasks, rng=rng, variation=1.0, action_noise=noise, **(expert_kwargs or {}))
    first_done: dict[str, int] = {}
    hits: set[str] = set()
    phase_steps: dict[str, int] = defaultdict(int)
    total, prev_key, prev_info, actions = 0.0, None, None, []
    for step in range(1, max_steps + 1):
        action = expert.act()
        key = _phase_key(expert)
        if prev_key is not None and key != prev_key and prev_info[1] >= prev_info[2]:
            hits.add(prev_info[0])
        if key is not None:
            wp = expert._plan[expert._phase]
            # fixed-length phases (gripper closing: min_steps = max_steps) never count as hitting their limit
            limit = wp.max_steps if wp.min_steps < wp.max_steps else wp.max_steps + 1
            prev_info = (f"{expert.tasks[expert.task_index]}/{wp.name}", expert._phase_steps, limit)
            phase_steps[prev_info[0]] += 1
        prev_key = key
        actions.append(action)
        _, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        for t in tasks:
            if t not in first_done and subtask_done(env.data.qpos, t):
                first_done[t] = step
        if expert.finished or terminated or truncated:
            break
    env.close()
    acts = np.asarray(actions)
    return {
        "seed": seed,
        "return": total,
        "steps": step,
        "first_done": first_done,
        "limit_hits": sorted(hits),
        "phase_steps": dict(phase_steps),
        "action_change": float(np.abs(np.diff(acts, axis=0)).mean()) if len(acts) > 1 else 0.0,
    }


def _profile_job(job: tuple) -> dict[str, Any]:
    return profile_episode(*job)


def _map(jobs: list, workers: int) -> list:
    if workers == 1:
        return [_profile_job(j) for j in jobs]
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(workers) as pool:
        return list(pool.imap(_profile_job, jobs, chunksize=2))


def summarise_profiles(rows: list[dict[str, Any]], tasks: Sequence[str]) -> dict[str, Any]:
    """Return, per-subtask success, first-done medians and phase step-limit hit shares of a set of episodes."""
    n = len(rows)
    hit_counts: dict[str, int] = defaultdict(int)
    for r in rows:
        for h in r["limit_hits"]:
            hit_counts[h] += 1
    counts = np.bincount([len(r["first_done"]) for r in rows], minlength=len(tasks) + 1)
    return {
        "episodes": n,
        "mean_return": float(np.mean([r["return"] for r in rows])),
        "all_done": float(np.mean([len(r["first_done"]) == len(tasks) for r in rows])),
        "done_count_histogram": counts.tolist(),
        "subtask_success": {t: float(np.mean([t in r["first_done"] for r in rows])) for t in tasks},
        "first_done_median": {
            t: float(np.median([r["first_done"][t] for r in rows if t in r["first_done"]]))
            if any(t in r["first_done"] for r in rows)
            else None
            for t in tasks
        },
        "limit_hit_share": {k: v / n for k, v in sorted(hit_counts.items(), key=lambda kv: -kv[1])},
        "mean_action_change": float(np.mean([r["action_change"] for r in rows])),
        "mean_steps": float(np.mean([r["steps"] for r in rows])),
    }


def _expert_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    from sb3_extract.envs.kitchen_data import parse_rate

    return {"short_retreats": parse_rate(args.short_retreats), "held_handovers": parse_rate(args.held_handovers)}


def cmd_oracle(args: argparse.Namespace) -> dict[str, Any]:
    from sb3_extract.envs.kitchen import TARGET_TASKS

    expert = _expert_kwargs(args)
    jobs = [(TARGET_TASKS, args.seed_base + s, args.max_steps, 0.0, expert) for s in range(args.seeds)]
    start = time.time()
    out = summarise_profiles(_map(jobs, args.workers), TARGET_TASKS)
    out["seconds"] = time.time() - start
    return out


def cmd_subtasks(args: argparse.Namespace) -> dict[str, Any]:
    from sb3_extract.envs.kitchen import ALL_SUBTASKS

    out: dict[str, Any] = {}
    expert = _expert_kwargs(args)
    start = time.time()
    for task in ALL_SUBTASKS:
        jobs = [((task,), 10_000 + s, 200, 0.03, expert) for s in range(args.seeds)]
        out[task] = summarise_profiles(_map(jobs, args.workers), (task,))
        print(task, json.dumps({k: out[task][k] for k in ("all_done", "first_done_median", "limit_hit_share")}), flush=True)
    out["seconds"] = time.time() - start
    return out


# ---------------------------------------------------------------------------------------------------- dataset stats
def _full_qpos(obs: np.ndarray) -> np.ndarray:
    # the kitchen observation holds the robot's qpos (0:9) and the objects' qpos (18:39)
    return np.concatenate([obs[..., 0:9], obs[..., 18:39]], axis=-1)


def context_stats(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Bottom-burner frames with the microwave open and the kettle moved, and bottom burner -> light switch there."""
    from sb3_extract.envs.kitchen import ALL_SUBTASKS, TARGET_TASKS, subtask_done

    bb = ALL_SUBTASKS.index("bottom burner")
    frames, bb_frames, episodes_bb_light, target_orders, target_done = 0, 0, 0, 0, 0
    for ep in episodes:
        qpos = _full_qpos(ep["observations"][:-1])
        subtask = ep["subtask"][:-1]
        context = np.array([subtask_done(q, "microwave") and subtask_done(q, "kettle") for q in qpos])
        in_bb = subtask == bb
        bb_frames += int(np.sum(in_bb))
        frames += int(np.sum(in_bb & context))
        target_orders += int(_episode_order(ep) == tuple(TARGET_TASKS))
        # bottom burner done in context, then the light switch done right after it
        done_seq = _completion_sequence(_full_qpos(ep["observations"]))
        target_done += int(tuple(t for t, _ in done_seq) == tuple(TARGET_TASKS))
        for a, b in zip(done_seq, done_seq[1:], strict=False):
            if (a[0], b[0]) == ("bottom burner", "light switch"):
                q = _full_qpos(ep["observations"][a[1]])
                if subtask_done(q, "microwave") and subtask_done(q, "kettle"):
                    episodes_bb_light += 1
    return {
        "bottom_burner_frames": bb_frames,
        "bottom_burner_frames_in_context": frames,
        "episodes_bb_then_light_in_context": episodes_bb_light,
        "episodes_with_target_order": target_orders,
        "episodes_completing_target_in_order": target_done,
    }


def _completion_sequence(qpos: np.ndarray) -> list[tuple[str, int]]:
    """(subtask, first frame done) in the order the subtasks got done."""
    from sb3_extract.envs.kitchen import ALL_SUBTASKS, subtask_done

    first: dict[str, int] = {}
    for t in ALL_SUBTASKS:
        done = [i for i, q in enumerate(qpos) if subtask_done(q, t)]
        if done and not subtask_done(qpos[0], t):
            first[t] = done[0]
    return sorted(first.items(), key=lambda kv: kv[1])


def window_compressibility(groups: dict[Any, list[np.ndarray]], dims: int = PCA_DIMS) -> dict[str, Any]:
    """Per group of (WINDOW, 9) action windows: variance explained by ``dims`` PCA components and the drift per joint
    (``mean_j |sum_t (a_hat - a)_{t,j}|``) of the ``dims``-d reconstruction, averaged over the group's windows."""
    out: dict[str, Any] = {}
    for key, windows in sorted(groups.items(), key=lambda kv: str(kv[0])):
        if len(windows) <= dims:
            continue
        x = np.stack(windows).reshape(len(windows), -1)
        mean = x.mean(0)
        _, s, vt = np.linalg.svd(x - mean, full_matrices=False)
        explained = float((s[:dims] ** 2).sum() / max((s**2).sum(), 1e-12))
        recon = (x - mean) @ vt[:dims].T @ vt[:dims] + mean
        err = (recon - x).reshape(len(windows), WINDOW, -1)
        drift = float(np.abs(err.sum(1)).mean())
        out[str(key)] = {"windows": len(windows), "pca_explained": explained, "drift_per_joint": drift}
    return out


def _windows(actions: np.ndarray, start: int, end: int) -> list[np.ndarray]:
    return [actions[s : s + WINDOW] for s in range(start, end - WINDOW + 1, WINDOW)]


def _runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    runs, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            runs.append((start, i, int(labels[start])))
            start = i
    return runs


def load_episodes(path: str) -> list[dict[str, Any]]:
    from sb3_extract.envs.kitchen_data import load_kitchen_dataset

    dataset = load_kitchen_dataset(path)
    out = []
    for ep in dataset.iterate_episodes():
        infos = ep.infos
        out.append(
            {
                "observations": np.asarray(ep.observations),
                "actions": np.asarray(ep.actions),
                "subtask": np.asarray(infos["subtask"]),
                "completed": int(np.asarray(infos["tasks_completed"])[-1]),
                "attempt": np.asarray(infos["attempt"]) if "attempt" in infos else None,
                "wasted": np.asarray(infos["wasted"]) if "wasted" in infos else None,
            }
        )
    return out


def _episode_order(episode: dict[str, Any]) -> tuple[str, ...]:
    # the subtasks the episode worked on, completed to the dataset order they begin (an episode cut at a failure or
    # one whose expert gave up does not show its last subtasks)
    from sb3_extract.envs.kitchen import ALL_SUBTASKS
    from sb3_extract.envs.kitchen_data import DATASET_ORDERS

    if "order" in episode:
        return episode["order"]
    labels = tuple(ALL_SUBTASKS[s] for s in dict.fromkeys(episode["subtask"].tolist()) if s >= 0)
    return next((tuple(o) for o in DATASET_ORDERS if tuple(o[: len(labels)]) == labels), labels)


def dataset_stats(episodes: list[dict[str, Any]], extraction: bool = True, cluster_seeds: int = 1) -> dict[str, Any]:
    """Length, completion per order, context, compressibility (and the default extraction's segments)."""
    from sb3_extract.envs.kitchen import ALL_SUBTASKS

    lengths = np.array([len(e["actions"]) for e in episodes])
    by_order: dict[str, list[bool]] = defaultdict(list)
    for e in episodes:
        by_order[" > ".join(_episode_order(e))].append(e["completed"] == 4)
    groups: dict[Any, list[np.ndarray]] = defaultdict(list)
    for e in episodes:
        for start, end, label in _runs(e["subtask"][:-1]):
            if label >= 0:
                groups[ALL_SUBTASKS[label]].extend(_windows(e["actions"], start, end))
    out: dict[str, Any] = {
        "episodes": len(episodes),
        "frames": int(lengths.sum()),
        "mean_episode_length": float(lengths.mean()),
        "completion": float(np.mean([e["completed"] == 4 for e in episodes])),
        "mean_subtasks_completed": float(np.mean([e["completed"] for e in episodes])),
        "order_completion": {k: {"episodes": len(v), "complete": float(np.mean(v))} for k, v in sorted(by_order.items())},
        "mean_action_change": float(np.mean([np.abs(np.diff(e["actions"], axis=0)).mean() for e in episodes])),
        "compressibility_by_subtask": window_compressibility(groups),
    }
    if all(e["wasted"] is not None for e in episodes):
        out["wasted_share"] = float(np.concatenate([e["wasted"][1:] for e in episodes]).mean())
    out.update(context_stats(episodes))
    if extraction:
        out.update(extraction_stats(episodes, cluster_seeds))
    return out


def default_extraction(episodes: list[dict[str, Any]], **cluster: Any) -> Any:
    """The default extraction of the episodes: the state embedder (each step's observation) and
    ``ClusterConfig(n_skills=8, **cluster)`` (``cluster`` sets the K-means seed, algorithm, seedings...)."""
    from sb3_extract.offline.cluster import ClusterConfig, extract_skills

    embeddings = [e["observations"][: len(e["actions"])].astype(np.float32) for e in episodes]
    return extract_skills(embeddings, ClusterConfig(n_skills=8, **cluster))


def extraction_stats(episodes: list[dict[str, Any]], cluster_seeds: int = 1) -> dict[str, Any]:
    """Segments of the default extraction (state embedder of the observations, ``ClusterConfig(n_skills=8, seed=0)``)
    and the compressibility of 30-step windows grouped by extracted skill. With ``cluster_seeds`` > 1 also the median
    segment of the same extraction with K-means seeds ``0..cluster_seeds-1`` (its spread over seeds: on 120 episodes
    of the default data seeds 0-4 gave medians from 28 to 46)."""
    extraction = default_extraction(episodes, seed=0)
    by_seed = {0: extraction}
    for seed in range(1, cluster_seeds):
        by_seed[seed] = default_extraction(episodes, seed=seed)
    lengths = np.array([len(s) for s in extraction.segments])
    groups: dict[Any, list[np.ndarray]] = defaultdict(list)
    for s in extraction.segments:
        groups[f"skill {s.skill}"].extend(_windows(episodes[s.trajectory]["actions"], s.start, s.end))
    frames = lengths.sum()
    return {
        "segments": len(lengths),
        "median_segment": float(np.median(lengths)),
        "mean_segment": float(lengths.mean()),
        "frames_in_segments_over_30": float(lengths[lengths > WINDOW].sum() / max(frames, 1)),
        **last_segment_stats(episodes, extraction.segments),
        "compressibility_by_skill": window_compressibility(groups),
        **({"median_segment_by_cluster_seed": {
            seed: float(np.median([len(s) for s in ex.segments])) for seed, ex in by_seed.items()
        }} if cluster_seeds > 1 else {}),
    }


def last_segment_stats(episodes: list[dict[str, Any]], segments: Sequence[Any]) -> dict[str, Any]:
    """Each episode's last segment against the others: its median length, the median of all the others, and (where
    the episodes carry their per-frame ``subtask``) the share of last segments that run over more than one subtask.
    On the default data the last one is where the 4th subtask's approach and work fall into one cluster with the end
    of the 3rd."""
    last: dict[int, Any] = {}
    for s in segments:
        if s.trajectory not in last or s.start > last[s.trajectory].start:
            last[s.trajectory] = s
    last_ones = set(last.values())  # once, not per segment
    others = [len(s) for s in segments if s not in last_ones]
    out: dict[str, Any] = {
        "median_last_segment": float(np.median([len(s) for s in last.values()])) if last else float("nan"),
        "median_segment_without_last": float(np.median(others)) if others else float("nan"),
    }
    if last and all(episodes[t].get("subtask") is not None for t in last):
        spans = [len(set(episodes[t]["subtask"][s.start:s.end].tolist()) - {-1}) for t, s in last.items()]
        out["last_segments_over_two_subtasks"] = float(np.mean([n >= 2 for n in spans]))
    return out


def cmd_dataset(args: argparse.Namespace) -> dict[str, Any]:
    episodes = load_episodes(args.path)
    gen = Path(args.path) / "generation.json"
    generation = json.loads(gen.read_text()) if gen.is_file() else None
    if generation is not None:
        # episode i follows orders[i % len(orders)] (an episode cut at a failure does not show its last subtasks)
        orders = generation["orders"]
        for i, e in enumerate(episodes):
            e["order"] = tuple(orders[i % len(orders)])
    out = dataset_stats(episodes, cluster_seeds=args.cluster_seeds)
    if generation is not None:
        draws = generation.get("draws")
        if draws:
            by_order: dict[str, list[bool]] = defaultdict(list)
            for i, d in enumerate(draws):
                by_order[" > ".join(orders[i % len(orders)])].append(d == 1)
            out["first_draw_completion_by_order"] = {k: float(np.mean(v)) for k, v in sorted(by_order.items())}
            generation = {k: v for k, v in generation.items() if k != "draws"}
        out["generation"] = generation
    return out


# ---------------------------------------------------------------------------------------------------- main's data
def instrumented_episode(episode: int, seed: int, order: Sequence[str], max_steps: int = 450) -> dict[str, Any]:
    """Replicates ``generate_episode`` of the expert under test and marks wasted frames: those of subtask attempts
    that ended without their subtask done (retried attempts and failed tails)."""
    from sb3_extract.envs.experts import KitchenExpert, perturb_start
    from sb3_extract.envs.kitchen import ALL_SUBTASKS, KitchenTaskEnv, subtask_done

    seq = np.random.SeedSequence([int(seed), int(episode)])
    env_seed = int(seq.generate_state(1)[0] % (2**31 - 1))
    rng = np.random.default_rng(seq)
    env = KitchenTaskEnv(tasks=order, max_episode_steps=max_steps)
    env.reset(seed=env_seed)
    obs = perturb_start(env, rng)
    expert = KitchenExpert(env, order, rng=rng, variation=1.0, action_noise=0.03)
    observations, actions, attempt_ids = [obs], [], []
    subtasks = [ALL_SUBTASKS.index(order[0])]
    completed = 0
    for _ in range(max_steps):
        action = expert.act()
        attempt_ids.append(None if expert.finished else (expert.task_index, expert._attempts))
        obs, _, terminated, truncated, info = env.step(action)
        subtasks.append(-1 if expert.current_task is None else ALL_SUBTASKS.index(expert.current_task))
        completed = info["tasks_completed"]
        observations.append(obs)
        actions.append(action)
        if terminated or truncated or expert.finished:
            break
    env.close()
    # an attempt is wasted when its subtask was not done by the time the attempt ended
    wasted = np.zeros(len(actions), dtype=bool)
    ends: dict[Any, int] = {}
    for i, a in enumerate(attempt_ids):
        ends[a] = i
    qpos = _full_qpos(np.asarray(observations))
    for a, end in ends.items():
        if a is None:
            continue
        task = order[a[0]]
        if not subtask_done(qpos[end + 1], task):
            wasted[[i for i, b in enumerate(attempt_ids) if b == a]] = True
    return {
        "observations": np.asarray(observations),
        "actions": np.asarray(actions),
        "subtask": np.asarray(subtasks),
        "completed": int(completed),
        "attempt": None,
        "wasted": np.concatenate([[False], wasted]),
    }


def _instrumented_job(job: tuple) -> dict[str, Any]:
    return instrumented_episode(*job)


def cmd_episodes(args: argparse.Namespace) -> dict[str, Any]:
    from sb3_extract.envs.kitchen_data import DATASET_ORDERS

    jobs = [(i, args.seed, DATASET_ORDERS[i % len(DATASET_ORDERS)]) for i in range(args.episodes)]
    start = time.time()
    episodes = [_instrumented_job(j) for j in jobs]
    out = dataset_stats(episodes)
    out["seconds"] = time.time() - start
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("oracle", "subtasks"):
        p = sub.add_parser(name)
        p.add_argument("--seeds", type=int, default=100)
        p.add_argument("--max-steps", type=int, default=280)
        p.add_argument("--workers", type=int, default=1)
        p.add_argument("--seed-base", type=int, default=30_000, help="first seed (oracle)")
        # the data's handover settings (as sb3_extract.envs.kitchen_data's options of the same names)
        p.add_argument("--short-retreats", default="0", help="e.g. 0.5, or per subtask 'kettle=0.5'")
        p.add_argument("--held-handovers", default="0", help="e.g. 0.25, or per subtask 'kettle=0.25'")
    p = sub.add_parser("dataset")
    p.add_argument("--path", required=True)
    p.add_argument("--cluster-seeds", type=int, default=1,
                   help="also report the median segment of the default extraction under K-means seeds 0..N-1")
    p = sub.add_parser("episodes")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    commands = {"oracle": cmd_oracle, "subtasks": cmd_subtasks, "dataset": cmd_dataset, "episodes": cmd_episodes}
    out = commands[args.command](args)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
