#!/usr/bin/env python
"""Is an expert that moves on at each subtask's reward (no putting down, letting go or backing off after it) still
an expert?  A feasibility check for the data lever of ``docs/benchmarks.md`` item 16, before any generator change.

The oracle on the target order (seeds ``30000 + s``, 280 steps, the start perturbations, no action noise, as
``benchmarks/kitchen_experts.py``'s oracle row), once with the library's expert and once with a subclass that drops
the rest of its plan as soon as the env rewards the subtask it works on. Reported: mean return, all four done in
order, the mean episode length (the expert stops once all four are done), and how many subtasks are still done at
the episode's end (a kettle let
go in the air may fall off its burner: the env's reward is latched, the data's next states are not).

    PYTHONPATH=. python move_on_at_reward.py [--episodes 40] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO))

from sb3_extract.envs.experts import expert as expert_module  # noqa: E402
from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv, subtask_done  # noqa: E402


class MoveOnExpert(expert_module.KitchenExpert):
    """The scripted expert, moving on to the next subtask at the step its current one is done."""

    def _act(self) -> np.ndarray:
        if not self.finished and self._plan and subtask_done(self.env.data.qpos, self.tasks[self.task_index]):
            self._advance_task()
        return super()._act()


def oracle(episodes: int, move_on: bool) -> dict[str, Any]:
    """``run_expert`` on the target order with the library's expert or :class:`MoveOnExpert`."""
    original = expert_module.KitchenExpert
    expert_module.KitchenExpert = MoveOnExpert if move_on else original  # run_expert looks the class up here
    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=280)
    rows = []
    try:
        for s in range(episodes):
            result = expert_module.run_expert(env, TARGET_TASKS, seed=30_000 + s, max_steps=280, perturb=True,
                                              variation=1.0, action_noise=0.0)
            still_done = sum(subtask_done(env.data.qpos, t) for t in result["done"])
            rows.append({**result, "still_done": int(still_done)})
    finally:
        expert_module.KitchenExpert = original
        env.close()
    return {"move_on_at_reward": move_on, "episodes": episodes,
            "mean_return": float(np.mean([r["return"] for r in rows])),
            "all_four_in_order": float(np.mean([r["success"] for r in rows])),
            "mean_steps": float(np.mean([r["steps"] for r in rows])),
            "still_done_at_end": float(np.mean([r["still_done"] for r in rows])),
            "subtasks_done": {t: float(np.mean([t in r["done"] for r in rows])) for t in TARGET_TASKS}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    out = [oracle(args.episodes, move_on) for move_on in (False, True)]
    for row in out:
        print(json.dumps(row), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
