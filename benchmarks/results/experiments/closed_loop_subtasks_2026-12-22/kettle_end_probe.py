#!/usr/bin/env python
"""Where does the bottom burner become impossible: at the kettle's reward, or after the skills' own kettle?

From the expert's target-order runs (the env's fixed start, seeds ``--seed + e``) three kinds of start state for the
bottom burner, the third subtask:

- ``expert, retreated``: where the expert begins the burner (its kettle plan done, the retreat included; what
  ``stage_probe.py --stage 2`` starts from);
- ``expert, at the reward``: the first env step at which the kettle is rewarded (the expert still at the kettle);
- ``expert, let go``: where the expert has put the kettle down and opened the fingers (its retreat begins);
- ``skills' kettle``: from where the expert begins the kettle, the library's priors (argument-prior mean) run until
  the kettle is rewarded; the decision boundary there.

From each, the priors run ``--decisions`` skills (sampled and mean z, ``--trials`` each) and the burner's rate is
counted, and the scripted expert's burner plan alone is run from the same states (can the burner be done from
there at all?); ``+ kettle's last part`` forces the kettle's third skill part first (``--kettle-last-skill``), to test whether
the kettle's end (release and retreat) is what the burner needs. The arm's distance (joints 0-6, rad, L2) to the
retreated expert's and the kettle's position error tell how the states differ.

    PYTHONPATH=.:benchmarks python kettle_end_probe.py --library LIB [--starts 4] [--trials 8] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO))

import stage_probe  # noqa: E402
from stage_probe import Start  # noqa: E402


def expert_kettle_states(starts: int, seed: int) -> list[tuple[Start, Start, Start, Start]]:
    """Per episode: (kettle begun, kettle rewarded, kettle let go, burner begun) states of the expert on the target
    order ("let go": the kettle's plan has put it down and opened the fingers, and begins its retreat)."""
    marks = {
        "begun": lambda env, expert: expert.current_task == "kettle" and env.tasks_completed == 1,
        "rewarded": lambda env, expert: env.tasks_completed == 2,
        "let go": lambda env, expert: expert.current_task == "kettle" and expert.current_phase == "retreat",
        "retreated": lambda env, expert: expert.current_task == "bottom burner" and env.tasks_completed == 2,
    }
    return [tuple(found[name] for name in marks) for found in stage_probe.expert_marks(marks, starts, seed, 400)]


def skills_kettle_state(env: Any, priors: Any, start: Start, seed: int, decisions: int = 8) -> Start | None:
    """Run the priors (argument mean) from ``start`` until the kettle is rewarded: that decision boundary's state."""
    base, used = env.unwrapped, start.used
    base.max_episode_steps = None  # run_probe leaves its budget there
    obs, _ = env.reset(seed=seed, options={"sim_state": start.state})
    env.last_low_action = start.last_action
    for _ in range(decisions):
        obs, _, terminated, truncated, info = env.step(stage_probe.prior_choice(priors, obs, mean_arg=True))
        used += int(info["skill_steps"])
        if base.tasks_completed >= 2:
            return Start(base.get_sim_state(), used, env.last_low_action)
        if terminated or truncated:
            break
    return None


def describe(env: Any, state: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """The arm's joint distance to ``reference`` and the kettle's distance from its goal."""
    from sb3_extract.envs.kitchen import subtask_distance

    env.reset(options={"sim_state": reference})
    arm_ref = env.unwrapped.data.qpos[:7].copy()
    env.reset(options={"sim_state": state})
    qpos = env.unwrapped.data.qpos
    return {"arm_distance": float(np.linalg.norm(qpos[:7] - arm_ref)),
            "gripper": float(qpos[7] + qpos[8]),
            "kettle_error": float(subtask_distance(qpos, "kettle"))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True)
    parser.add_argument("--starts", type=int, default=4)
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--decisions", type=int, default=5)
    parser.add_argument("--kettle-last-skill", type=int, default=20, help="skill id of the kettle's last part")
    parser.add_argument("--seed", type=int, default=30_000)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)

    import torch as th

    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    th.set_num_threads(1)
    th.manual_seed(args.seed)
    library = SkillLibrary.load(args.library, device="cpu")
    env = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), library)
    priors = stage_probe.prior_policy(env, library)
    episodes = expert_kettle_states(args.starts, args.seed)
    kinds: dict[str, list[tuple[Start, np.ndarray]]] = {"expert, retreated": [], "expert, at the reward": [],
                                                         "expert, let go": [], "skills' kettle": []}
    for e, (begun, rewarded, let_go, retreated) in enumerate(episodes):
        kinds["expert, retreated"].append((retreated, retreated.state))
        kinds["expert, at the reward"].append((rewarded, retreated.state))
        kinds["expert, let go"].append((let_go, retreated.state))
        for t in range(args.trials):  # the first of the priors' runs that does the kettle
            own = skills_kettle_state(env, priors, begun, args.seed + 100 * e + t)
            if own is not None:
                kinds["skills' kettle"].append((own, retreated.state))
                break
    probes = {
        "priors": lambda obs, k: stage_probe.prior_choice(priors, obs),
        "priors, mean z": lambda obs, k: stage_probe.prior_choice(priors, obs, mean_arg=True),
        "+ kettle's last part": lambda obs, k: stage_probe.prior_choice(
            priors, obs, args.kettle_last_skill if k == 0 else None, mean_arg=True),
    }
    results: dict[str, Any] = {}
    try:
        for kind, states in kinds.items():
            shape = [describe(env, start.state, ref) for start, ref in states]
            row: dict[str, Any] = {"states": len(states), "steps_used": [s.used for s, _ in states],
                                   **{key: float(np.mean([d[key] for d in shape])) for key in shape[0]}} if states \
                else {"states": 0}
            # the scripted expert's burner plan alone from the same states: can the burner be done from there at all?
            hits = [stage_probe.expert_probe(env.unwrapped, start.state, ["bottom burner"], args.seed + 1000 * s + t,
                                             max(280 - start.used, 1))[0]
                    for s, (start, _) in enumerate(states) for t in range(args.trials)]
            row["expert's burner plan"] = float(np.mean(hits)) if hits else float("nan")
            for name, act in probes.items():
                hits = [stage_probe.run_probe(env, start.state, args.seed + 1000 * s + t, act, args.decisions,
                                              max(280 - start.used, 1), start.last_action)[0]
                        for s, (start, _) in enumerate(states) for t in range(args.trials)]
                row[name] = float(np.mean(hits)) if hits else float("nan")
            results[kind] = row
            print(kind, json.dumps(row), flush=True)
    finally:
        env.close()
    if args.json:
        Path(args.json).write_text(json.dumps({"library": args.library, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
