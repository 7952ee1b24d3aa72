"""Where a closed-loop library's skills fail a subtask that the recorded actions complete (diagnostic).

For each attempt of the named subtasks in the first N episodes (as ``skill_replay.py --per-subtask``: from the recorded
state where the expert started it, for the recorded number of steps), print one JSON line: the step at which the raw
replay and the skills reach the goal (-1: never), the skills' closest distance to it, per 30-step window the ratio of
executed to recorded sum |a| ("gain") and the drift per joint, and how far the replayed robot joints are from the
recorded ones at a few steps.

    python subtask_probe.py LIBRARY DATASET EXTRACTION "top burner,bottom burner" [EPISODES]
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/
from skill_replay import ClosedLoopPlayer, _runs, _segments_by_episode, episode_seeds  # noqa: E402

from sb3_extract.envs.kitchen import ALL_SUBTASKS, COMPLETION_THRESHOLD, KitchenTaskEnv, subtask_distance  # noqa: E402
from sb3_extract.envs.kitchen_data import load_kitchen_dataset  # noqa: E402
from sb3_extract.library import SkillLibrary  # noqa: E402


def first_hit(distances: np.ndarray) -> int:
    hits = np.flatnonzero(distances < COMPLETION_THRESHOLD)
    return int(hits[0]) if len(hits) else -1


def main() -> None:
    th.set_num_threads(1)
    library_path, dataset_path, extraction_path, names = sys.argv[1:5]
    episodes = int(sys.argv[5]) if len(sys.argv) > 5 else 20
    library, dataset = SkillLibrary.load(library_path), load_kitchen_dataset(dataset_path)
    by_episode, seeds, envs = _segments_by_episode(extraction_path), episode_seeds(dataset), {}

    def play(name, state, plan, seed):
        env = envs.setdefault(name, KitchenTaskEnv(tasks=[name], max_episode_steps=None, robot_noise_ratio=0.01))
        env.reset(seed=seed)
        obs, distances, seen = env.set_sim_state(state), [], []
        steps = iter(plan) if not callable(plan) else None
        while (action := plan(obs) if steps is None else next(steps, None)) is not None:
            obs = env.step(action)[0]
            distances.append(subtask_distance(env.data.qpos, name))
            seen.append(obs)
        return np.array(distances), np.array(seen)

    indices = list(range(episodes))
    for index, episode in zip(indices, dataset.iterate_episodes(episode_indices=indices), strict=True):
        actions = np.asarray(episode.actions, dtype=np.float32)
        segments = sorted(by_episode[index], key=lambda s: s.start)
        states, recorded_obs = np.asarray(episode.infos["sim_state"]), np.asarray(episode.observations)
        for begin, end, label in _runs(np.asarray(episode.infos["subtask"])[: len(actions)]):
            name = ALL_SUBTASKS[label]
            if name not in names.split(","):
                continue
            seed = seeds[index] + begin
            raw, _ = play(name, states[begin], actions[begin:end], seed)
            player = ClosedLoopPlayer(library, actions, segments, begin, end, recorded_obs, "encoder")
            skills, seen = play(name, states[begin], player, seed)
            executed, recorded = np.asarray(player.executed), player.recorded
            windows = [(a, min(a + 30, end - begin)) for a in range(0, end - begin, 30)]
            joints = np.abs(seen[:, :9] - recorded_obs[begin + 1 : begin + 1 + len(seen), :9]).mean(1)
            print(json.dumps({
                "episode": index, "subtask": name, "steps": end - begin, "raw_hit": first_hit(raw),
                "skills_hit": first_hit(skills), "skills_min": round(float(skills.min()), 3),
                "gain": [round(float(np.abs(executed[a:b]).sum() / max(np.abs(recorded[a:b]).sum(), 1e-9)), 2)
                         for a, b in windows],
                "drift": [round(float(np.abs((executed[a:b] - recorded[a:b]).sum(0)).mean()), 2) for a, b in windows],
                "joint_gap": {t: round(float(joints[t]), 4) for t in (5, 15, 30, 45) if t < len(joints)},
            }), flush=True)
    for env in envs.values():
        env.close()


if __name__ == "__main__":
    main()
