#!/usr/bin/env python
"""Can the skills finish the next target subtask from where a policy stands? Exploration's odds, measured per skill.

A policy that has learned the target's first ``stage`` subtasks (say microwave and kettle) must find the next one
(the bottom burner) by exploring from the states it reaches. This script collects such states and, from each, runs
short skill sequences to count how often the next subtask is rewarded:

- start states: the scripted expert on the target order, stopped where it begins subtask ``stage`` (the target's
  context as the data shows it; ``--starts`` episodes from the env's fixed start), or a trained PriorSAC model's
  deterministic policy at the first decision boundary where it has ``stage`` subtasks (``--model``); each try gets
  the env steps the episode has left after its start (``--episode-steps``, 280 as in the benchmark; 0: no limit);
- ``priors``: the frozen priors sampled (``d ~ p_d``, ``z ~ p_z``, as PriorSAC's warm-up and its prior-regularised
  policy explore), ``--decisions`` skills in a row; ``priors, mean z``: the same with the argument prior's mean (is its
  spread what fails?);
- ``skill d``: skill ``d`` forced once with ``z ~ p_z(.|s, d)``, then the priors for the remaining decisions
  (``--no-skills`` leaves these out: with many skills they are most of the probe's time);
- ``skill d held`` (with ``--hold``): skill ``d`` forced for every decision, a new ``z ~ p_z(.|s, d)`` each time (a
  subtask the data does as several windows of one skill needs that skill again and again);
- ``policy``: the model's own stochastic policy (with ``--model``), ``--decisions`` skills in a row;
- ``expert``: the scripted expert's plan for the next subtask, run from the start state within the same env-step
  budget (no skills): is the state itself one the subtask can be done from? A policy's start that the expert finishes
  from but the skills do not puts the limit on the skills; one the expert cannot finish from either, on how the
  policy got there.

With ``--subtasks N`` a try counts only when the next ``N`` target subtasks are all rewarded (the expert plans all
``N``): from a policy's state after the microwave, ``--stage 1 --subtasks 2`` asks whether the skills' own way
through the kettle leaves a state the bottom burner can be done from.

Each probe runs ``--trials`` times from every start. A skill whose rate is near 0 from every start cannot be found by
exploration near the prior; a clearly positive rate that RL still never exploits points at the critic or the
exploration schedule instead::

    python benchmarks/stage_probe.py --library LIB [--stage 2] [--starts 10] [--trials 10] [--decisions 3]
        [--model RUN/model_80000.zip] [--hold] [--no-skills] [--subtasks 1]
        [--json probe.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # `python benchmarks/stage_probe.py` from a checkout without an install
    sys.path.insert(0, str(REPO))


class Start(NamedTuple):
    """A probe's start: the simulator state, the env steps used to get there and the low-level action executed last
    (a ``start_from_previous_action`` library's first skill starts from it)."""

    state: np.ndarray
    used: int
    last_action: np.ndarray


def expert_marks(marks: dict[str, Callable[[Any, Any], bool]], starts: int, seed: int,
                 max_steps: int = 280) -> list[dict[str, Start]]:
    """The scripted expert on the target order from the env's fixed start (episode ``e`` seeded ``seed + e``): per
    episode, the first state at which each ``marks[name](env, expert)`` holds, checked before every step (episodes
    where some mark is not met within ``max_steps`` are skipped)."""
    from sb3_extract.envs.experts import KitchenExpert
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv

    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None)
    found_all = []
    try:
        for episode in range(starts):
            env.reset(seed=seed + episode)
            expert = KitchenExpert(env, TARGET_TASKS, rng=np.random.default_rng(seed + episode))
            action = np.zeros(env.action_space.shape, dtype=np.float32)
            found: dict[str, Start] = {}
            for used in range(max_steps):
                for name, met in marks.items():
                    if name not in found and met(env, expert):
                        found[name] = Start(env.get_sim_state(), used, action)
                if len(found) == len(marks):
                    found_all.append(found)
                    break
                action = np.asarray(expert.act(), dtype=np.float32)
                env.step(action)
    finally:
        env.close()
    return found_all


def expert_starts(stage: int, starts: int, seed: int, max_steps: int = 280) -> list[Start]:
    """Where the scripted expert, on the target order from the env's fixed start, has done the first ``stage``
    subtasks and begins the next (episodes that do not get there within ``max_steps`` are skipped)."""
    from sb3_extract.envs.kitchen import TARGET_TASKS

    def begins(env: Any, expert: Any) -> bool:
        return expert.current_task == TARGET_TASKS[stage] and env.tasks_completed == stage

    return [found["start"] for found in expert_marks({"start": begins}, starts, seed, max_steps)]


def model_starts(model: Any, env: Any, stage: int, starts: int, seed: int, max_steps: int = 280) -> list[Start]:
    """The first decision boundary where ``model``'s deterministic policy has ``stage`` target subtasks, within
    ``max_steps`` (``env``: the ``SkillEnvWrapper``)."""
    states = []
    base = env.unwrapped
    for episode in range(starts):
        base.max_episode_steps = max_steps
        obs, _ = env.reset(seed=seed + episode)
        terminated = truncated = False
        used = 0
        while not (terminated or truncated):
            if base.tasks_completed == stage:
                states.append(Start(base.get_sim_state(), used, env.last_low_action))
                break
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            used += int(info["skill_steps"])
    return states


def run_probe(env: Any, state: np.ndarray, seed: int, act: Any, decisions: int,
              budget: int | None = None, last_action: np.ndarray | None = None,
              subtasks: int = 1) -> tuple[bool, int, float]:
    """From ``state`` (the wrapper's last action set to ``last_action``, zero if not given), up to ``decisions`` skills
    chosen by ``act(obs, k) -> flat action`` within ``budget`` env steps (``None``: no limit): were the next
    ``subtasks`` target subtasks rewarded, how many env steps did it take, and how close did the next one's object
    come to its goal (``subtask_distance`` at the decision boundaries, the start included)."""
    from sb3_extract.envs.kitchen import subtask_distance

    base = env.unwrapped
    base.max_episode_steps = budget  # the env truncates there, and the skill running then stops
    obs, _ = env.reset(seed=seed, options={"sim_state": state})
    if last_action is not None:
        env.last_low_action = last_action
    stage, steps = base.tasks_completed, 0
    task = base.tasks[stage]
    closest = subtask_distance(base.data.qpos, task)
    for k in range(decisions):
        obs, _, terminated, truncated, info = env.step(act(obs, k))
        steps += int(info["skill_steps"])
        closest = min(closest, subtask_distance(base.data.qpos, task))
        if base.tasks_completed >= stage + subtasks:
            return True, steps, closest
        if terminated or truncated:
            break
    return False, steps, closest


def prior_policy(env: Any, library: Any) -> Any:
    """The library's frozen priors as a :class:`SkillPolicy` over ``env`` (a ``SkillEnvWrapper``), to sample from."""
    from sb3_extract.algos.prior_sac.policies import SkillPolicy, skill_storage_space

    return SkillPolicy(env.observation_space, skill_storage_space(library), lambda _: 0.0, library=library)


def prior_choice(priors: Any, obs: np.ndarray, forced: int | None = None, mean_arg: bool = False) -> np.ndarray:
    """A flat ``[d, z]`` action from the priors at ``obs``: ``d ~ p_d`` (or ``forced``), ``z ~ p_z(.|s, d)`` (or its
    mean with ``mean_arg``)."""
    import torch as th

    if forced is None and not mean_arg:
        return priors.predict_prior(obs[None])[0]
    obs_tensor, _ = priors.obs_to_tensor(obs[None])
    with th.no_grad():
        dist = priors.prior(obs_tensor)
        skill = dist.sample_skills() if forced is None else th.tensor([forced])
        z = dist.squash(dist.mean[th.arange(1), skill]) if mean_arg else dist.rsample_arg(skill)
    return priors.to_flat(skill, z).numpy()[0]


def expert_probe(env: Any, state: np.ndarray, tasks: list[str], seed: int,
                 budget: int | None) -> tuple[bool, int, float]:
    """From ``state``, the scripted expert's plan for ``tasks`` in order (plan randomisation drawn with ``seed``), for
    at most ``budget`` env steps (``None``: until its plan ends): were they all done, in how many env steps, and how
    close did the first one's object come to its goal (``subtask_distance`` at every step)."""
    from sb3_extract.envs.experts import KitchenExpert
    from sb3_extract.envs.kitchen import subtask_distance, subtask_done

    env.reset(seed=seed, options={"sim_state": state})
    expert = KitchenExpert(env, list(tasks), rng=np.random.default_rng(seed), retries=0)
    closest = subtask_distance(env.data.qpos, tasks[0])
    steps = 0
    while not expert.finished and (budget is None or steps < budget):
        env.step(expert.act())
        steps += 1
        closest = min(closest, subtask_distance(env.data.qpos, tasks[0]))
        if all(subtask_done(env.data.qpos, task) for task in tasks):
            return True, steps, closest
    return False, steps, closest


def probe(library_path: str, stage: int = 2, starts: int = 10, trials: int = 10, decisions: int = 3,
          model_path: str | None = None, seed: int = 30_000, episode_steps: int | None = 280,
          hold: bool = False, subtasks: int = 1, skills: bool = True) -> dict[str, Any]:
    """All probes from all start states; rates of the next subtask being rewarded (see the module docstring).
    ``episode_steps``: the episode's length, so each try gets what the episode has left after its start state
    (``None``: tries without a time limit). ``hold``: also each skill forced for every decision. ``subtasks``: a try
    counts when the next ``subtasks`` target subtasks are all rewarded. ``skills``: the per-skill probes."""
    import torch as th

    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv, subtask_distance
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    if not 0 <= stage < len(TARGET_TASKS):
        raise ValueError(f"--stage must be in [0, {len(TARGET_TASKS) - 1}] (subtasks already done), got {stage}")
    if not 1 <= subtasks <= len(TARGET_TASKS) - stage:
        raise ValueError(f"--subtasks must be in [1, {len(TARGET_TASKS) - stage}] after stage {stage}, got {subtasks}")
    goal = TARGET_TASKS[stage:stage + subtasks]
    th.set_num_threads(1)
    th.manual_seed(seed)
    library = SkillLibrary.load(library_path, device="cpu")
    env = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), library)
    priors = prior_policy(env, library)
    model = None
    try:
        if model_path:
            from sb3_extract.algos import PriorSAC

            model = PriorSAC.load(model_path, env=env, device="cpu")
            states = model_starts(model, env, stage, starts, seed, episode_steps or 1000)
        else:
            states = expert_starts(stage, starts, seed, episode_steps or 1000)
        if not states:
            raise ValueError(f"no start state reached stage {stage} in {starts} episodes: nothing to probe from")

        start_distance = []
        for state, _, _ in states:
            env.reset(options={"sim_state": state})
            start_distance.append(subtask_distance(env.unwrapped.data.qpos, TARGET_TASKS[stage]))
        print(f"{len(states)} start states; {TARGET_TASKS[stage]} at distance {np.median(start_distance):.3f} from its "
              f"goal (median; done below COMPLETION_THRESHOLD)", flush=True)

        def prior_action(obs: np.ndarray, forced: int | None = None, mean_arg: bool = False) -> np.ndarray:
            return prior_choice(priors, obs, forced, mean_arg)

        def budget(start: Start) -> int | None:
            return None if episode_steps is None else episode_steps - start.used

        results: dict[str, Any] = {}
        per_start, closest = _tries(states, trials, lambda s, start, t: expert_probe(
            env.unwrapped, start.state, goal, seed + 1000 * s + t, budget(start)))
        _record(results, "expert", per_start, closest, trials, goal)

        probes: dict[str, Any] = {"priors": lambda obs, k: prior_action(obs),
                                  "priors, mean z": lambda obs, k: prior_action(obs, mean_arg=True)}
        for skill in range(library.n_skills if skills else 0):
            probes[f"skill {skill}"] = lambda obs, k, d=skill: prior_action(obs, d if k == 0 else None)
        if hold:
            for skill in range(library.n_skills):
                probes[f"skill {skill} held"] = lambda obs, k, d=skill: prior_action(obs, d)
        if model is not None:
            probes["policy"] = lambda obs, k: model.predict(obs, deterministic=False)[0]
        for name, act in probes.items():
            per_start, closest = _tries(states, trials, lambda s, start, t, act=act: run_probe(
                env, start.state, seed + 1000 * s + t, act, decisions, budget(start), start.last_action, subtasks))
            _record(results, name, per_start, closest, trials, goal)
    finally:
        env.close()
    return {"library": library_path, "model": model_path, "stage": stage, "next_subtask": TARGET_TASKS[stage],
            "subtasks": list(goal),
            "starts": len(states), "steps_used": [start.used for start in states], "episode_steps": episode_steps,
            "start_distance": float(np.median(start_distance)),
            "trials": trials, "decisions": decisions, "probes": results}


def _tries(states: list[Start], trials: int, try_once: Any) -> tuple[list[float], list[float]]:
    """``try_once(start_index, start, trial) -> (hit, steps, closest)`` ``trials`` times from every start: the hit rate
    per start and every try's closest distance."""
    per_start, closest = [], []
    for s, start in enumerate(states):
        tries = [try_once(s, start, t) for t in range(trials)]
        per_start.append(float(np.mean([hit for hit, _, _ in tries])))
        closest.extend(distance for _, _, distance in tries)
    return per_start, closest


def _record(results: dict[str, Any], name: str, per_start: list[float], closest: list[float], trials: int,
            tasks: list[str]) -> None:
    """Store one probe's rates under ``results[name]`` and print them."""
    results[name] = {"rate": float(np.mean(per_start)), "starts_with_a_hit": int(sum(r > 0 for r in per_start)),
                     "per_start": per_start, "median_closest_distance": float(np.median(closest))}
    named = f"next subtask{'s' if len(tasks) > 1 else ''} ({', '.join(tasks)})"
    print(f"{name}: {named} rewarded in {results[name]['rate']:.3f} of {trials} x {len(per_start)} "
          f"tries; from {results[name]['starts_with_a_hit']} of {len(per_start)} starts; closest to its goal "
          f"{results[name]['median_closest_distance']:.3f} (median)", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True, help="skill library folder")
    parser.add_argument("--stage", type=int, default=2, help="target subtasks already done at the start states")
    parser.add_argument("--starts", type=int, default=10, help="episodes to collect start states from")
    parser.add_argument("--trials", type=int, default=10, help="tries of every probe from every start")
    parser.add_argument("--decisions", type=int, default=3, help="skills per try")
    parser.add_argument("--model", default=None, help="a PriorSAC zip: its policy's states, and its own probe")
    parser.add_argument("--seed", type=int, default=30_000)
    parser.add_argument("--episode-steps", type=int, default=280,
                        help="episode length: each try gets what is left of it after its start (0: no limit)")
    parser.add_argument("--hold", action="store_true", help="also each skill forced for every decision")
    parser.add_argument("--no-skills", action="store_true", help="leave out the per-skill probes")
    parser.add_argument("--subtasks", type=int, default=1, help="target subtasks a try must finish (in order)")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args(argv)
    if min(args.starts, args.trials, args.decisions) < 1:
        raise SystemExit("--starts, --trials and --decisions must be >= 1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    out = probe(args.library, args.stage, args.starts, args.trials, args.decisions, args.model, args.seed,
                args.episode_steps or None, args.hold, args.subtasks,
                not args.no_skills)
    print(f"start states after {np.median(out['steps_used']):.0f} env steps (median; {out['steps_used']})")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
