"""How much of an open-loop library's action error is the expert's own noise, which no open-loop plan can predict?

The scripted expert adds Gaussian action noise (``action_noise``, 0.03 by default, x 0.2 in its precise phases) and
the data records the noisy actions. A decoder that reproduced the expert's noiseless commands exactly would still err
by that noise against the recorded actions. This script regenerates a dataset's first episodes with the same
generator settings, the expert patched to keep each command before its noise (the episodes are bit-identical to the
recorded ones: checked), and then:

- splits the library's error: ``|a_hat - a|`` (against the recorded actions, what ``skill_replay.py`` reports),
  ``|a - a_clean|`` (the noise itself: the floor of the first), ``|a_hat - a_clean|``;
- replays each subtask's stretch from its recorded start (as ``skill_replay.py --per-subtask``) with the recorded
  actions (``raw``), the noiseless commands (``clean``: a perfect open-loop decoder of the expert's intent), and
  the library's plan (``decoder``), and two controls with the expert's noise no longer the one its later commands
  answered: ``mirrored`` (``a_clean - n``) and ``shuffled`` (``a_clean`` plus the stretch's noise in shuffled time
  order)::

    python noise_floor_replay.py --library LIB --dataset DATASET --extraction EXTRACTION --episodes 20 \
        --short-retreats 0.5 --held-handovers kettle=0.25 [--json out.json]

The generator settings must be the dataset's (``configs/kitchen_kettle_held.yaml``: the two above); a mismatch is
refused, as the regenerated noisy actions would differ from the recorded ones.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[4]
for _path in (REPO, REPO / "benchmarks"):  # the package from a checkout without an install; skill_replay.py there
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from skill_replay import (  # noqa: E402
    SubtaskEnvs,
    _segments_by_episode,
    episode_seeds,
    load_open_loop_library,
    skill_plan,
    subtask_stretches,
)

from sb3_extract.envs.kitchen_data import parse_rate  # noqa: E402

MODES = ("raw", "clean", "mirrored", "shuffled", "decoder")


def clean_commands(index: int, seed: int, order: tuple[str, ...], settings: dict[str, Any],
                   recorded: np.ndarray) -> np.ndarray:
    """The expert's actions without its noise, for the draw of episode ``index`` whose actions are ``recorded``.

    The expert smooths its commands (``a_t = (1 - beta) c_t + beta a_{t-1}``) after adding the noise to ``c_t``; the
    clean actions run the same smoothing over the noiseless commands, ``a~_t = (1 - beta) c~_t + beta a~_{t-1}``,
    where ``c~_t`` is what the expert commanded at the recorded state ``s_t`` before its noise.
    """
    from sb3_extract.envs import kitchen_data
    from sb3_extract.envs.experts.expert import KitchenExpert

    noisy_of, act_of = KitchenExpert._noisy, KitchenExpert._act
    log: list[np.ndarray] = []
    shadow: dict[int, Any] = {}

    def keep_command(self: Any, action: np.ndarray, scale: float = 1.0) -> np.ndarray:
        self._clean_command = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return noisy_of(self, action, scale)

    def act_twice(self: Any) -> np.ndarray:
        self._clean_command = None
        noisy = act_of(self)  # the noisy command; _smooth() runs next with the recorded last action
        command = noisy if self._clean_command is None else self._clean_command  # a step without noise: the same
        recorded_last = self._last_action
        self._last_action = shadow.get(id(self))  # the clean chain's own last action, for the same smoothing
        log.append(np.asarray(self._smooth(command), dtype=np.float64))
        shadow[id(self)] = log[-1]
        self._last_action = recorded_last
        return noisy

    KitchenExpert._noisy, KitchenExpert._act = keep_command, act_twice  # type: ignore[method-assign]
    try:
        for draw in range(kitchen_data.MAX_DRAWS):
            log.clear()
            shadow.clear()
            episode = kitchen_data.generate_episode(index, seed, order, **settings, draw=draw)
            actions = episode["actions"]
            if actions.shape == recorded.shape and np.array_equal(actions.astype(np.float32), recorded):
                clean = np.asarray(log[: len(actions)], dtype=np.float32)
                # one clean action per executed one, within a few noise deviations of it
                if len(clean) < len(actions) or np.abs(actions - clean).max() > 6 * settings["action_noise"]:
                    raise SystemExit(f"episode {index}: the expert's clean actions do not line up with its actions")
                return clean
    finally:
        KitchenExpert._noisy, KitchenExpert._act = noisy_of, act_of  # type: ignore[method-assign]
    raise SystemExit(f"episode {index}: no draw reproduces the recorded actions; are the generator settings the "
                     "dataset's (--short-retreats, --held-handovers, --action-noise)?")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", required=True, help="an open-loop skill library folder")
    parser.add_argument("--dataset", required=True, help="kitchen Minari dataset folder (scripted)")
    parser.add_argument("--extraction", required=True, help="extraction folder of that dataset")
    parser.add_argument("--episodes", type=int, default=20, help="first episodes to regenerate and replay")
    parser.add_argument("--seed", type=int, default=0, help="the dataset's seed")
    parser.add_argument("--action-noise", type=float, default=0.03)
    parser.add_argument("--short-retreats", type=parse_rate, default=0.0, help="e.g. 0.5, or per subtask 'kettle=0.25'")
    parser.add_argument("--held-handovers", type=parse_rate, default=0.0, help="as --short-retreats")
    parser.add_argument("--max-steps", type=int, default=450)
    parser.add_argument("--robot-noise", type=float, default=0.01, help="the kitchen's robot_noise_ratio")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()

    import torch as th

    from sb3_extract.envs.kitchen_data import DATASET_ORDERS, load_kitchen_dataset

    th.set_num_threads(1)
    library = load_open_loop_library(args.library)
    settings = dict(max_steps=args.max_steps, action_noise=args.action_noise, variation=1.0, keep_failures=False,
                    retreat_turn=0.0, short_retreats=args.short_retreats, held_handovers=args.held_handovers,
                    finish_last_plan=False)
    dataset = load_kitchen_dataset(args.dataset)
    by_episode = _segments_by_episode(args.extraction)
    seeds = episode_seeds(dataset)
    envs = SubtaskEnvs(args.robot_noise)
    rng = np.random.default_rng(0)  # the shuffles: fixed, so a rerun replays the same

    attempts, errors, drifts = [], defaultdict(list), defaultdict(list)
    indices = list(range(min(args.episodes, dataset.total_episodes)))
    for index, episode in zip(indices, dataset.iterate_episodes(episode_indices=indices), strict=True):
        actions = np.asarray(episode.actions, dtype=np.float32)
        clean = clean_commands(index, args.seed, tuple(DATASET_ORDERS[index % len(DATASET_ORDERS)]), settings,
                               actions)
        plan, _ = skill_plan(library, actions, sorted(by_episode[index], key=lambda s: s.start))
        states = np.asarray(episode.infos["sim_state"])
        for name, begin, end, _ in subtask_stretches(envs, episode):
            seed = seeds[index] + begin
            stretch = slice(begin, end)
            noise = actions[stretch] - clean[stretch]
            plans = {"raw": actions[stretch], "clean": clean[stretch], "decoder": plan[stretch],
                     # the same noise, no longer the one the expert's later commands answered
                     "mirrored": np.clip(clean[stretch] - noise, -1.0, 1.0),
                     "shuffled": np.clip(clean[stretch] + noise[rng.permutation(len(noise))], -1.0, 1.0)}
            attempt = {"episode": index, "subtask": name,
                       **{mode: envs.run(name, states[begin], plan_, seed) for mode, plan_ in plans.items()}}
            for key, diff in (("decoder vs recorded", plan - actions), ("noise", actions - clean),
                              ("decoder vs clean", plan - clean)):
                errors[key].append(np.abs(diff[stretch]))
                # the drift a joint-velocity command integrates: |sum of the error| per 30 steps and dimension
                drifts[key].extend(np.abs(diff[t : min(t + 30, end)].sum(0)).mean() for t in range(begin, end, 30))
            attempts.append(attempt)
            print(json.dumps(attempt), flush=True)
    envs.close()

    error = {key: float(np.concatenate(parts).mean()) for key, parts in errors.items()}
    drift = {key: float(np.mean(parts)) for key, parts in drifts.items()}
    tally: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for attempt in attempts:
        for name in (attempt["subtask"], "all"):
            tally[name]["attempts"] += 1
            for mode in MODES:
                tally[name][mode] += attempt[mode]
    print(f"{'subtask':<15} {'attempts':>8} " + " ".join(f"{mode:>8}" for mode in MODES))
    for name, t in sorted(tally.items(), key=lambda kv: kv[0] == "all"):
        print(f"{name:<15} {t['attempts']:>8} " + " ".join(f"{t[mode]:>8}" for mode in MODES))
    raw = max(tally["all"]["raw"], 1)
    print("share of raw: " + ", ".join(f"{mode} {tally['all'][mode] / raw:.0%}" for mode in MODES[1:]))
    print("mean |error| per action dim along the stretches: " + ", ".join(f"{k} {v:.4f}" for k, v in error.items()))
    print("drift (|sum of the error| per 30 steps and dim): " + ", ".join(f"{k} {v:.3f}" for k, v in drift.items()))
    if args.json:
        Path(args.json).write_text(json.dumps({"library": args.library, "episodes": len(indices), "error": error,
                                               "drift": drift, "tally": tally, "attempts": attempts}, indent=1))


if __name__ == "__main__":
    main()
