#!/usr/bin/env python
"""Where does a trained skill policy stop? A decision-by-decision trace of PriorSAC on the kitchen target task.

For each episode (deterministic policy by default) every high-level decision is logged with its stage (the target
subtasks rewarded before it, in order, as the return counts them), the skill chosen, the policy's and the frozen
prior's probability of that skill, both twin critics' ``min_i Q_i(s, d, z_d)`` for every skill ``d`` at the policy's
mean argument ``z_d``, and the env steps the skill ran. The summary groups decisions by stage: which skills the policy
picks there, how often a stage is left, and the critic's value per stage::

    python benchmarks/policy_trace.py --model RUN/model_300000.zip --library LIB [--episodes 10] [--stochastic]
        [--json trace.json]

``RUN`` is a run folder of ``benchmarks/run.py`` (``<out>/cache/runs/extract/seed0``), ``LIB`` the library it trained
on (``<out>/cache/library_extract_*/final_library``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter, defaultdict
from typing import Any

import numpy as np


def trace_episode(model: Any, env: Any, seed: int, deterministic: bool) -> dict[str, Any]:
    """One episode of ``model`` in ``env`` (a ``SkillEnvWrapper`` of the target task), one record per decision."""
    import torch as th

    from sb3_extract.envs.kitchen import TARGET_TASKS, subtask_done

    base = env.unwrapped
    obs, _ = env.reset(seed=seed)
    policy = model.policy
    decisions, total, done_tasks = [], 0.0, set()
    terminated = truncated = False
    while not (terminated or truncated):
        obs_tensor, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            dist, prior = policy.actor(obs_tensor), policy.prior(obs_tensor)
            mean_args = dist.squash(dist.mean)  # (1, K, Z)
            q_values = th.min(th.stack(policy.critic.per_skill(obs_tensor, mean_args)), dim=0).values[0]
        flat, _ = model.predict(obs, deterministic=deterministic)
        skill = int(round(float(np.asarray(flat).reshape(-1)[0])))
        stage = int(round(total))  # target subtasks rewarded so far (in order, as the return counts them)
        obs, reward, terminated, truncated, info = env.step(flat)
        total += float(reward)
        done_tasks |= {t for t in TARGET_TASKS if subtask_done(base.data.qpos, t)}
        decisions.append({
            "stage": stage, "skill": skill, "steps": int(info["skill_steps"]),
            "pi": float(dist.probs[0, skill]), "prior": float(prior.probs[0, skill]),
            "q": [float(v) for v in q_values], "reward": float(reward), "stage_after": int(round(total)),
        })
    # "touched": target subtasks seen done at some decision boundary, in or out of order
    return {"seed": seed, "return": total, "touched": [t for t in TARGET_TASKS if t in done_tasks],
            "decisions": decisions}


def summarise(episodes: list[dict[str, Any]], n_skills: int) -> dict[str, Any]:
    """Per stage: decisions, skill choices, share of decisions that complete a subtask, mean max-Q and its skill."""
    by_stage: dict[int, list[dict[str, Any]]] = defaultdict(list)
    for episode in episodes:
        for decision in episode["decisions"]:
            by_stage[decision["stage"]].append(decision)
    stages = {}
    for stage, decisions in sorted(by_stage.items()):
        q = np.array([d["q"] for d in decisions])
        stages[stage] = {
            "decisions": len(decisions),
            "skills": dict(sorted(Counter(d["skill"] for d in decisions).items())),
            "advance_share": float(np.mean([d["stage_after"] > stage for d in decisions])),
            "mean_q": [round(float(v), 3) for v in q.mean(0)],
            "mean_pi_chosen": float(np.mean([d["pi"] for d in decisions])),
            "mean_prior_chosen": float(np.mean([d["prior"] for d in decisions])),
            "mean_steps": float(np.mean([d["steps"] for d in decisions])),
        }
    final = Counter(int(round(e["return"])) for e in episodes)
    return {"episodes": len(episodes), "mean_return": float(np.mean([e["return"] for e in episodes])),
            "final_stage_counts": {k: final.get(k, 0) for k in range(5)}, "n_skills": n_skills, "stages": stages}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, help="a PriorSAC zip saved by benchmarks/run.py")
    parser.add_argument("--library", required=True, help="the skill library the model trained on")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=20_000, help="first episode seed")
    parser.add_argument("--max-episode-steps", type=int, default=280)
    parser.add_argument("--stochastic", action="store_true", help="sample the policy instead of its mode")
    parser.add_argument("--json", default=None, help="write the episodes and the summary here")
    args = parser.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym
    import torch as th

    import sb3_extract
    from sb3_extract.algos import PriorSAC
    from sb3_extract.wrapper import SkillEnvWrapper

    th.set_num_threads(1)
    env = SkillEnvWrapper(gym.make(sb3_extract.KITCHEN_TARGET_ENV_ID, max_episode_steps=args.max_episode_steps),
                          library=args.library)
    model = PriorSAC.load(args.model, env=env, device="cpu")
    episodes = [trace_episode(model, env, args.seed + i, not args.stochastic) for i in range(args.episodes)]
    summary = summarise(episodes, env.library.n_skills)
    print(json.dumps(summary, indent=1))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"summary": summary, "episodes": episodes}, handle)
    return 0


if __name__ == "__main__":
    sys.exit(main())
