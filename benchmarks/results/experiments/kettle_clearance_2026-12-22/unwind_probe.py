#!/usr/bin/env python
"""Is the bottom burner's failure after an unfinished kettle the knob plan's start posture, or the kettle in the way?

The scripted burner plan succeeds from the expert's retreated state (1.00) but only in 0.38-0.44 of tries from its
state at the kettle's reward or just after letting go (``kettle_end_probe.py``). The plan moves to the knob's stand-off
posture in joint space ("unwind", ``plans.PRE_POSTURES``) only when the wrist is flipped. This probe runs the same plan
from the same states with that joint-space move always first (``plans.WRIST_FLIP_THRESHOLD`` < 0): if the failures
are the start posture, the rate goes to about 1 from every state. (Measured: the unwind is there already after every
kettle, the wrist being flipped, so the two rows agree.) "clear first" puts the kettle plan's own retreat (back off
12 cm along the approach axis, 3 cm up, fingers open) before the burner plan: if the failures are the arm's
joint-space unwind sweeping the kettle from a hand still beside it, this rate goes to about 1. The kettle's
displacement during the burner plan (m) is reported for each.

    PYTHONPATH=.:benchmarks python unwind_probe.py [--starts 4] [--trials 8] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[3]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(HERE.parent / "closed_loop_subtasks_2026-12-22"))

import stage_probe  # noqa: E402
from kettle_end_probe import expert_kettle_states  # noqa: E402

#: the kettle's position in the kitchen's qpos (its free joint's translation)
KETTLE = slice(23, 26)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--starts", type=int, default=4)
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--seed", type=int, default=30_000)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)

    from sb3_extract.envs.experts import plans
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv

    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None)
    episodes = expert_kettle_states(args.starts, args.seed)
    kinds = {"expert, at the reward": 1, "expert, let go": 2, "expert, retreated": 3}
    default_threshold, default_make_plan = plans.WRIST_FLIP_THRESHOLD, plans.make_plan

    def clear_first(task, model, data, p, ee_site, rng=None):  # noqa: ANN001, ANN202 (make_plan's signature)
        plan = default_make_plan(task, model, data, p, ee_site, rng=rng)
        return [plans._retreat(data, ee_site, 0.12, plans.RETREAT_SPEED * p.speed_scale, lift=0.03), *plan]

    from sb3_extract.envs.experts import expert as expert_module
    results: dict[str, dict[str, float]] = {}
    for kind, index in kinds.items():
        row: dict[str, float] = {}
        variants = (("burner plan", default_threshold, default_make_plan),
                    ("burner plan, unwind first", -1.0, default_make_plan),
                    ("burner plan, clear first", default_threshold, clear_first))
        for plan, threshold, make_plan in variants:
            plans.WRIST_FLIP_THRESHOLD, expert_module.make_plan = threshold, make_plan
            runs, moved = [], []
            for s, ep in enumerate(episodes):
                for t in range(args.trials):
                    env.reset(options={"sim_state": ep[index].state})
                    kettle = env.data.qpos[KETTLE].copy()
                    runs.append(stage_probe.expert_probe(env, ep[index].state, ["bottom burner"],
                                                         args.seed + 1000 * s + t, max(280 - ep[index].used, 1)))
                    moved.append(float(np.linalg.norm(env.data.qpos[KETTLE] - kettle)))
            row[plan] = float(np.mean([done for done, _, _ in runs]))
            row[plan + ": kettle moved"] = float(np.mean(moved))
            row[plan + ": steps"] = float(np.mean([steps for done, steps, _ in runs if done])) if any(
                done for done, _, _ in runs) else float("nan")
        plans.WRIST_FLIP_THRESHOLD, expert_module.make_plan = default_threshold, default_make_plan
        results[kind] = row
        print(kind, json.dumps(row), flush=True)
    env.close()
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
