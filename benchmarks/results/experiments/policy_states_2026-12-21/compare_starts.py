#!/usr/bin/env python
"""Where does a trained policy stand when it has done the microwave and the kettle, against the scripted expert?

Collects stage-2 start states as `benchmarks/stage_probe.py` does (the expert's, and a PriorSAC model's deterministic
policy at its first decision with 2 target subtasks) and prints, per start: env steps used, the arm's joints, the
gripper, the kettle's position, the microwave's and the bottom knob's joints, the hand's position; then the expert's
plan for the bottom burner from each start without a time limit (steps to finish, or how far the knob got).

Then the swap test: the expert's start with the policy's arm (joints, gripper and their velocities) and the policy's
start with the expert's arm, everything else kept; the expert's plan and the library's priors (``--decisions`` skills,
as `stage_probe.py`'s ``priors`` probe, no time limit) from each. If the arm's posture is what fails, the expert's
scene with the policy's arm fails like the policy's start, and the policy's scene with the expert's arm succeeds.

    python compare_starts.py --library LIB --model RUN/model_60000.zip [--starts 6] [--stage 2]
    python compare_starts.py --library NEW_LIB --model RUN/model_60000.zip --model-library LIB   # another library's
                                                                                                # skills from them
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO))


def describe(env, state) -> dict:
    from sb3_extract.envs.kitchen import SUBTASK_INDICES

    env.reset(seed=0, options={"sim_state": state})
    q = env.data.qpos
    hand = env.data.site_xpos[mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")]
    return {
        "arm": np.round(q[:7], 2).tolist(),
        "gripper": np.round(q[7:9], 3).tolist(),
        "kettle_xyz": np.round(q[SUBTASK_INDICES["kettle"]][:3], 3).tolist(),
        "microwave": round(float(q[SUBTASK_INDICES["microwave"]][0]), 2),
        "bottom_knob": np.round(q[SUBTASK_INDICES["bottom burner"]], 3).tolist(),
        "hand": np.round(hand, 3).tolist(),
    }


ARM = slice(0, 9)  # the Franka's 7 joints and 2 fingers, first in qpos and qvel


def with_arm(env, scene: np.ndarray, arm: np.ndarray) -> np.ndarray:
    """The simulator state ``scene`` with the arm's joints and velocities taken from the state ``arm``."""
    env.reset(seed=0, options={"sim_state": arm})
    qpos, qvel = env.data.qpos[ARM].copy(), env.data.qvel[ARM].copy()
    env.reset(seed=0, options={"sim_state": scene})
    env.data.qpos[ARM], env.data.qvel[ARM] = qpos, qvel
    mujoco.mj_forward(env.model, env.data)
    return env.get_sim_state()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--library", required=True)
    parser.add_argument("--model", required=True)
    parser.add_argument("--model-library", default=None,
                        help="the library the model was trained with, if not --library: the policy's starts come from "
                             "it, the skills and priors probed from them from --library")
    parser.add_argument("--starts", type=int, default=6)
    parser.add_argument("--stage", type=int, default=2)
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--decisions", type=int, default=5)
    parser.add_argument("--first-skill", type=int, default=None, help="swap test: this skill first, then the priors")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    import stage_probe

    from sb3_extract.algos import PriorSAC
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    task = TARGET_TASKS[args.stage]
    library = SkillLibrary.load(args.library, device="cpu")
    wrapped = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), library)
    own = wrapped
    if args.model_library is not None:
        own = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None),
                              SkillLibrary.load(args.model_library, device="cpu"))
    model = PriorSAC.load(args.model, env=own, device="cpu")
    groups = {
        "expert": stage_probe.expert_starts(args.stage, args.starts, 30_000),
        "policy": stage_probe.model_starts(model, own, args.stage, args.starts, 30_000),
    }
    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None)
    for name, starts in groups.items():
        print(f"== {name}: {len(starts)} starts")
        for i, start in enumerate(starts):
            tries = [stage_probe.expert_probe(env, start.state, task, 7_000 + 100 * i + t, None) for t in range(args.trials)]
            done = [steps for hit, steps, _ in tries if hit]
            print(f"  used {start.used:3d} {describe(env, start.state)}")
            print(f"      expert, no time limit: {len(done)}/{args.trials} done (steps {done}); closest "
                  f"{[round(c, 3) for _, _, c in tries]}")
    priors = stage_probe.prior_policy(wrapped, library)

    def act(obs: np.ndarray, k: int) -> np.ndarray:
        return stage_probe.prior_choice(priors, obs, args.first_skill if k == 0 else None)

    # each case: the simulator state and the last action (the arm's: what a previous-action library starts from)
    pairs = list(zip(groups["expert"], groups["policy"], strict=False))
    for name, make in (("expert's scene, policy's arm", lambda e, p: (with_arm(env, e.state, p.state), p.last_action)),
                       ("policy's scene, expert's arm", lambda e, p: (with_arm(env, p.state, e.state), e.last_action)),
                       ("expert's start as it is", lambda e, p: (e.state, e.last_action)),
                       ("policy's start as it is", lambda e, p: (p.state, p.last_action))):
        expert_hits = prior_hits = tries = 0
        for i, (e, p) in enumerate(pairs):
            state, last = make(e, p)
            for t in range(args.trials):
                expert_hits += stage_probe.expert_probe(env, state, task, 7_000 + 100 * i + t, None)[0]
                prior_hits += stage_probe.run_probe(wrapped, state, 9_000 + 100 * i + t, act, args.decisions, None,
                                                    last)[0]
                tries += 1
        first = "" if args.first_skill is None else f"skill {args.first_skill} first, then "
        print(f"{name}: expert {expert_hits}/{tries}, {first}priors {prior_hits}/{tries} ({args.decisions} skills, "
              "no limit)", flush=True)
    env.close()
    wrapped.close()


if __name__ == "__main__":
    main()
