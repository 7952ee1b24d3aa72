#!/usr/bin/env python
"""How far is a policy's hand at stage 2 (microwave and kettle done) from the scripted expert's: position and
orientation of the ``end_effector`` site, against the expert's first stage-2 start (``stage_probe.expert_starts``).

    python hand_orientation.py --library LIB --model RUN/model.zip [--model RUN2/model.zip ...] [--starts 2]

Prints per policy start the position offset (m), the angle between the two orientations (degrees) and both hands'
approach (z) and x axes in world coordinates.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--library", required=True, help="the library the models were trained with")
    parser.add_argument("--model", action="append", required=True)
    parser.add_argument("--starts", type=int, default=2)
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco
    import stage_probe

    from sb3_extract.algos import PriorSAC
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    library = SkillLibrary.load(args.library, device="cpu")
    wrapped = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), library)
    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None)
    site = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")

    def hand(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        env.reset(seed=0, options={"sim_state": state})
        return env.data.site_xpos[site].copy(), env.data.site_xmat[site].reshape(3, 3).copy()

    expert_pos, expert_rot = hand(stage_probe.expert_starts(2, 1, 30_000)[0].state)
    print(f"expert: approach axis {np.round(expert_rot[:, 2], 2)}, x axis {np.round(expert_rot[:, 0], 2)}")
    for path in args.model:
        model = PriorSAC.load(path, env=wrapped, device="cpu")
        for start in stage_probe.model_starts(model, wrapped, 2, args.starts, 30_000):
            pos, rot = hand(start.state)
            turned = np.degrees(Rotation.from_matrix(expert_rot.T @ rot).magnitude())
            print(f"{path}: offset {np.round(pos - expert_pos, 3)} m, turned {turned:.1f}"
                  f" deg; approach axis {np.round(rot[:, 2], 2)}, x axis {np.round(rot[:, 0], 2)}", flush=True)


if __name__ == "__main__":
    main()
