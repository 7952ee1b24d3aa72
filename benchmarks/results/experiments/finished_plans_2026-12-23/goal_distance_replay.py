"""How far the closed-loop skills get where they miss: per attempt of the chosen subtasks, the subtask's goal distance
(``sb3_extract.envs.kitchen.subtask_distance``; done below 0.3) at the start, its minimum and its end, for the raw
replay and for the skills, and the skills' largest arm-joint deviation from the raw replay per third of the stretch.

    python goal_distance_replay.py LIBRARY DATASET EXTRACTION EPISODES "light switch,top burner"
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/
sys.path.insert(0, str(Path(__file__).resolve().parent))
import skill_replay as sr  # noqa: E402
from stop_rule_replay import SubtaskEnvs, load_replay, stretches  # noqa: E402


def main() -> None:
    from sb3_extract.envs.kitchen import COMPLETION_THRESHOLD, subtask_distance

    library_path, dataset_path, extraction, episodes, which = sys.argv[1:6]
    library, dataset, by_episode, seeds = load_replay(library_path, dataset_path, extraction)
    envs = SubtaskEnvs()

    def run(name: str, state: np.ndarray, plan: Any, seed: int) -> tuple[np.ndarray, np.ndarray]:
        env, obs = envs.start(name, state, seed)
        distances, arm = [subtask_distance(env.data.qpos, name)], []
        steps = None if callable(plan) else iter(plan)
        while (action := plan(obs) if steps is None else next(steps, None)) is not None:
            obs = env.step(action)[0]
            distances.append(subtask_distance(env.data.qpos, name))
            arm.append(obs[:9].copy())
        return np.array(distances), np.array(arm)

    print("completion threshold", COMPLETION_THRESHOLD)
    for index, name, begin, end, seed, episode in stretches(dataset, by_episode, seeds, int(episodes)):
        if name not in which.split(","):
            continue
        actions, state = episode["actions"], episode["states"][begin]
        raw, raw_arm = run(name, state, actions[begin:end], seed)
        player = sr.ClosedLoopPlayer(library, actions, episode["segments"], begin, end, episode["observations"], "encoder")
        skills, arm = run(name, state, player, seed)
        windows = [(s - begin, e - begin, k) for s, e, k in player.windows if e > begin and s < end]
        deviation = np.abs(arm - raw_arm[: len(arm)]).max(1)
        thirds = [round(float(part.max()), 3) for part in np.array_split(deviation, 3)]
        print(f"ep {index} {name}: {end - begin} steps, windows {windows}; raw {raw[0]:.2f} -> min {raw.min():.2f}, "
              f"end {raw[-1]:.2f}; skills min {skills.min():.2f}, end {skills[-1]:.2f} "
              f"(done: {skills[-1] < COMPLETION_THRESHOLD}); arm deviation per third {thirds}", flush=True)
    envs.close()


if __name__ == "__main__":
    main()
