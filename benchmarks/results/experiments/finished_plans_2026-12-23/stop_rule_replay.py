"""Per-subtask closed-loop replay with each skill window run three ways: for its recorded length (``skill_replay.py``'s
``ClosedLoopPlayer``), until its own stop (progress >= threshold or the maximum length, as ``SkillEnvWrapper`` runs a
skill), or for its recorded length with the stretch's last window going on to its own stop.

    python stop_rule_replay.py LIBRARY DATASET EXTRACTION EPISODES OUT.json
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/
import skill_replay as sr  # noqa: E402

MODES = ("recorded", "stop", "finish")


class StopRulePlayer(sr.ClosedLoopPlayer):
    """``mode='stop'``: every window until its own stop; ``mode='finish'``: recorded lengths, the last window on to
    its own stop."""

    def __init__(self, *args: Any, mode: str = "stop", **kwargs: Any) -> None:
        self.mode = mode
        super().__init__(*args, **kwargs)

    def _run(self) -> Any:
        lib = self.library
        windows = self._played_windows()
        for i, (start, end, skill, z) in enumerate(windows):
            before = sr.action_before(start, self.actions, self.executed[-1] if self.executed else None)
            state = lib.begin(skill, z[None], prev_action=before)
            for t in range(start, self.begin):
                lib.advance(state, self.recorded_obs[t][None])
            step, recorded_stop, last = max(start, self.begin) - start, min(end, self.end) - start, i == len(windows) - 1
            while step < lib.max_skill_len:
                action, progress = lib.advance(state, np.asarray(self._obs)[None])
                action = np.clip(action[0], lib.action_low, lib.action_high)
                self.executed.append(action)
                yield action
                step += 1
                own_stop = progress[0] >= lib.progress_threshold
                if self.mode == "stop" and own_stop:
                    break
                if self.mode == "finish" and step >= recorded_stop and (not last or own_stop):
                    break
            self.predicted_lengths.append(step)


class SubtaskEnvs:
    """One single-subtask kitchen per subtask, reused (a kitchen costs far more to build than to reset), each reset
    with the replay's seed and then the recorded start state, as ``skill_replay.subtask_attempts`` does."""

    def __init__(self, robot_noise: float = 0.01) -> None:
        self.robot_noise, self.envs = robot_noise, {}

    def start(self, name: str, state: np.ndarray, seed: int) -> tuple[Any, np.ndarray]:
        from sb3_extract.envs.kitchen import KitchenTaskEnv

        if name not in self.envs:
            self.envs[name] = KitchenTaskEnv(tasks=[name], max_episode_steps=None, robot_noise_ratio=self.robot_noise)
        env = self.envs[name]
        env.reset(seed=seed)
        return env, env.set_sim_state(state)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def load_replay(library_path: str, dataset_path: str, extraction: str) -> tuple[Any, Any, dict[int, list[Any]], list[int]]:
    """The library, the dataset, its segments by episode and its episodes' recorded seeds (one torch thread)."""
    import torch as th

    from sb3_extract.envs.kitchen_data import load_kitchen_dataset
    from sb3_extract.library import SkillLibrary

    th.set_num_threads(1)
    dataset = load_kitchen_dataset(dataset_path)
    return SkillLibrary.load(library_path), dataset, sr._segments_by_episode(extraction), sr.episode_seeds(dataset)


def stretches(dataset: Any, by_episode: dict[int, list[Any]], seeds: list[int], episodes: int) -> Any:
    """Each subtask stretch of the first ``episodes`` episodes as ``(index, name, begin, end, seed, episode)``:
    ``episode`` holds ``actions`` (float32), ``segments`` (by start), ``states`` and ``observations``."""
    from sb3_extract.envs.kitchen import ALL_SUBTASKS

    indices = list(range(episodes))
    for index, recorded in zip(indices, dataset.iterate_episodes(episode_indices=indices), strict=True):
        actions = np.asarray(recorded.actions, dtype=np.float32)
        episode = {"actions": actions, "segments": sorted(by_episode[index], key=lambda s: s.start),
                   "states": np.asarray(recorded.infos["sim_state"]), "observations": np.asarray(recorded.observations)}
        for begin, end, label in sr._runs(np.asarray(recorded.infos["subtask"])[: len(actions)]):
            yield index, ALL_SUBTASKS[label], begin, end, seeds[index] + begin, episode


def main() -> None:
    from sb3_extract.envs.kitchen import subtask_done

    library_path, dataset_path, extraction, episodes, out = sys.argv[1:6]
    library, dataset, by_episode, seeds = load_replay(library_path, dataset_path, extraction)
    envs = SubtaskEnvs()

    def run(name: str, state: np.ndarray, plan: Any, seed: int) -> bool:
        env, obs = envs.start(name, state, seed)
        sr._play(env, obs, plan)
        return bool(subtask_done(env.data.qpos, name))

    tally: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    last = None
    for index, name, begin, end, seed, episode in stretches(dataset, by_episode, seeds, int(episodes)):
        if last is not None and index != last:
            print(last, {k: dict(v) for k, v in tally.items()}, flush=True)
        last = index
        actions, state = episode["actions"], episode["states"][begin]
        if not run(name, state, actions[begin:end], seed):
            continue  # only the attempts the raw replay completes
        counts = tally[name]
        counts["raw"] += 1
        args = (library, actions, episode["segments"], begin, end, episode["observations"], "encoder")
        for mode in MODES:
            player = sr.ClosedLoopPlayer(*args) if mode == "recorded" else StopRulePlayer(*args, mode=mode)
            counts[mode] += run(name, state, player, seed)
            counts[mode + "_extra_steps"] += len(player.executed) - (end - begin)
    print(last, {k: dict(v) for k, v in tally.items()}, flush=True)
    envs.close()
    total = {m: sum(v[m] for v in tally.values()) for m in ("raw", *MODES)}
    print("TOTAL", total, {m: round(total[m] / total["raw"], 3) for m in total})
    Path(out).write_text(json.dumps({"per_subtask": {k: dict(v) for k, v in tally.items()}, "total": total}, indent=1))


if __name__ == "__main__":
    main()
