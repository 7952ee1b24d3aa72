#!/usr/bin/env python
"""Can a skill library reproduce its own kitchen demonstrations? An upper bound on what RL over its skills can reach.

For each dataset episode, from the episode's recorded initial simulator state, three action plans run open loop in
the kitchen with the episode's own subtask order:

- ``data``: the subtasks the (closed-loop) expert completed when the episode was recorded;
- ``raw``: the recorded actions replayed open loop. The env is reset with the episode's recorded seed before its
  recorded start state is restored, so its observation noise repeats too, and the replay reproduces a generated
  episode exactly (datasets without recorded seeds fall back to the episode index, and a replay then diverges);
- ``skills``: every extracted segment cut into windows of the library's maximum length, each window encoded by the
  library's argument encoder (posterior mean ``z``) and decoded by its decoder, ``(d, z)`` exactly as the data
  labels them. RL can only do as well as this where it picks the same skills, though it can pick other arguments.
  A closed-loop library (``decoder="closed_loop"``) runs each window one decoder step per env step on the states
  the replay meets, as ``SkillEnvWrapper`` would.

It also prints the decoder's action error on those windows (for a closed-loop library: of the actions it executed
along the replay) (mean ``|a_hat - a|`` per action dimension and
the mean ``|sum_t (a_hat_t - a_t)|`` per window: the position-target drift, since kitchen actions are joint-velocity
commands) and the predicted skill length against the window's. With ``--prior-episodes N`` it also runs the library's
priors alone in the kitchen target task (``d ~ p_d(d|s)``, ``z ~ p_z(z|s,d)`` squashed as PriorSAC squashes it, and
the priors' mode): the policy PriorSAC starts from, so the returns its exploration begins with. With
``--per-subtask`` it also replays each subtask alone, from the recorded state where the expert started it (the recorded
actions and the library's reconstruction of the same stretch; closed-loop libraries included): a skill's accuracy
without the drift a whole-episode replay accumulates. With ``--z-source prior`` every window gets the argument prior's
mean at its recorded first state instead of the encoder's argument: the data's skills, timing and states with the
arguments the priors propose, which separates a wrong argument prior from a wrong skill choice::

    python benchmarks/skill_replay.py --library LIB --dataset DATASET --extraction EXTRACTION [--episodes 10]
        [--prior-episodes 20] [--per-subtask] [--z-source prior] [--robot-noise 0.01] [--json out.json]

``DATASET`` is a kitchen Minari folder from ``sb3_extract.envs.kitchen_data`` (it records ``sim_state`` and
``subtask`` in its infos); ``EXTRACTION`` the folder ``sb3-extract extract`` wrote for it (``benchmarks/run.py``
caches both under ``benchmarks/results/cache``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # `python benchmarks/skill_replay.py` from a checkout without an install
    sys.path.insert(0, str(REPO))


def encode_windows(library: Any, actions: np.ndarray, segments: list[Any], z_source: str = "encoder",
                   observations: np.ndarray | None = None) -> tuple[list[tuple[int, int, int]], np.ndarray]:
    """The episode's segments cut into windows of the library's maximum length, ``(start, end, skill)``, and the
    argument of each in the decoder's space, all windows in one batch: the encoder's posterior mean of the window's
    actions (``z_source="encoder"``), or the argument prior's mean at the window's recorded first observation
    (``z_source="prior"``: what the priors would propose for the data's skill there; needs ``observations``)."""
    import torch as th

    max_len = library.max_skill_len
    windows = [(start, min(start + max_len, s.end), s.skill) for s in segments for start in range(s.start, s.end, max_len)]
    skills = th.as_tensor([skill for _, _, skill in windows])
    if z_source == "prior":
        if observations is None:
            raise ValueError("z_source='prior' needs the episode's recorded observations")
        first_obs = th.as_tensor(np.asarray(observations)[[start for start, _, _ in windows]], dtype=th.float32)
        with th.no_grad():
            mean, _ = library.model.arg_prior(first_obs)
            return windows, library.model.config.squash(mean[th.arange(len(windows)), skills]).numpy()
    if z_source != "encoder":
        raise ValueError(f"z_source must be 'encoder' or 'prior', got {z_source!r}")
    padded = np.zeros((len(windows), max_len, actions.shape[1]), dtype=np.float32)
    mask = np.zeros((len(windows), max_len), dtype=bool)
    for row, (start, end, _) in enumerate(windows):
        padded[row, : end - start] = actions[start:end]
        mask[row, : end - start] = True
    z = library.model.encode(th.from_numpy(padded), th.from_numpy(mask), skills)
    return windows, z.numpy()


def load_open_loop_library(path: str) -> Any:
    """The skill library at ``path``, refused with a ``SystemExit`` naming the problem if it is closed loop: an
    open-loop plan is a fixed action sequence, which a replay can compare with or mix into the recorded one before
    running it; a closed-loop library's actions depend on the states it meets."""
    from sb3_extract.library import SkillLibrary

    library = SkillLibrary.load(path)
    if library.closed_loop:
        raise SystemExit(f"{path} is a closed-loop library: its actions depend on the states it meets, so they cannot "
                         "be planned before the replay; pass an open-loop library")
    return library


def _window_stats(executed: np.ndarray, recorded: np.ndarray, predicted_length: int) -> dict[str, float]:
    error = executed - recorded
    return {"abs_error": float(np.abs(error).mean()), "drift": float(np.abs(error.sum(0)).mean()),
            "predicted_length": predicted_length, "length": len(recorded)}


def skill_plan(library: Any, actions: np.ndarray, segments: list[Any], z_source: str = "encoder",
               observations: np.ndarray | None = None) -> tuple[np.ndarray, list[dict[str, float]]]:
    """The episode's actions as an open-loop library reconstructs them, window by window, and per-window error
    statistics. All windows of the episode go through the encoder (or the argument prior, see :func:`encode_windows`)
    in one batch and through the decoder in one batch (one window at a time for a library whose skills start from the
    previous action: each from the last action planned before it, :func:`action_before`).
    """
    windows, z = encode_windows(library, actions, segments, z_source, observations)
    skills = np.array([skill for _, _, skill in windows])
    if not library.uses_previous_action:
        decoded, progress = library.decode(skills, z)
    planned: list[np.ndarray] = []
    stats = []
    for row, (start, end, skill) in enumerate(windows):
        if library.uses_previous_action:
            before = action_before(start, actions, planned[-1][-1] if planned else None)
            decoded_row, progress_row = library.decode(skill, z[row], prev_action=before)
        else:
            decoded_row, progress_row = decoded[row : row + 1], progress[row : row + 1]
        window = np.clip(decoded_row[0, : end - start], library.action_low, library.action_high)
        planned.append(window)
        stats.append(_window_stats(window, actions[start:end], library.skill_length(progress_row[0])))
    return np.concatenate(planned).astype(np.float32), stats


def action_before(start: int, recorded: np.ndarray, last_executed: np.ndarray | None) -> np.ndarray:
    """The action executed just before step ``start`` of a replay: the replay's own last one once it has executed
    any, else the recorded one (zero at the episode's start). Where a ``start_from_previous_action`` skill starts."""
    if last_executed is not None:
        return np.asarray(last_executed, dtype=np.float32)
    return recorded[start - 1] if start > 0 else np.zeros(recorded.shape[1], dtype=np.float32)


class ClosedLoopPlayer:
    """A closed-loop library's reconstruction of an episode: each window's ``(d, z)`` runs for the window's recorded
    length, one decoder step per env step on the states the replay meets (``player(obs) -> action``, ``None`` at the
    end). It keeps what it executed, for :meth:`stats`.

    ``begin`` / ``end``: play only the episode's steps ``[begin, end)`` (a replay started from the recorded state at
    ``begin``). A window that began before ``begin`` is first advanced over the ``recorded_obs`` of its earlier steps,
    so its decoder's state is the one it would have had: the closed-loop counterpart of cutting an open-loop plan.
    ``z_source``: where the windows' arguments come from (:func:`encode_windows`; ``"prior"`` reads ``recorded_obs``).
    """

    def __init__(self, library: Any, actions: np.ndarray, segments: list[Any], begin: int = 0, end: int | None = None,
                 recorded_obs: np.ndarray | None = None, z_source: str = "encoder") -> None:
        self.library = library
        self.windows, self.z = encode_windows(library, actions, segments, z_source, recorded_obs)
        self.actions = actions
        self.begin, self.end = begin, len(actions) if end is None else end
        if not 0 <= self.begin < self.end <= len(actions):
            raise ValueError(f"need 0 <= begin < end <= {len(actions)} steps, got begin={begin}, end={end}")
        if recorded_obs is None and any(start < self.begin < stop for start, stop, _ in self.windows):
            raise ValueError("begin falls inside a window: pass recorded_obs to advance its decoder to there")
        self.recorded = actions[self.begin : self.end]
        self.recorded_obs = None if recorded_obs is None else np.asarray(recorded_obs)
        self.executed: list[np.ndarray] = []
        self.predicted_lengths: list[int] = []
        self._obs: np.ndarray | None = None
        self._actions = self._run()

    def _played_windows(self) -> list[tuple[int, int, int, np.ndarray]]:
        return [(start, end, skill, z) for (start, end, skill), z in zip(self.windows, self.z, strict=True)
                if end > self.begin and start < self.end]

    def _run(self) -> Any:
        for start, end, skill, z in self._played_windows():
            before = action_before(start, self.actions, self.executed[-1] if self.executed else None)
            state = self.library.begin(skill, z[None], prev_action=before)
            for t in range(start, self.begin):  # the part of this window before the replay's start
                self.library.advance(state, self.recorded_obs[t][None])
            first, last = max(start, self.begin), min(end, self.end)
            stop = end - start
            for step in range(first - start, last - start):
                action, progress = self.library.advance(state, np.asarray(self._obs)[None])
                if stop == end - start and progress[0] >= self.library.progress_threshold:
                    stop = step + 1  # where the skill would have stopped itself
                action = np.clip(action[0], self.library.action_low, self.library.action_high)
                self.executed.append(action)
                yield action
            self.predicted_lengths.append(stop)

    def __call__(self, obs: np.ndarray) -> np.ndarray | None:
        self._obs = obs
        return next(self._actions, None)

    def stats(self) -> list[dict[str, float]]:
        """Per-window errors of the executed actions against the recorded ones (after the replay)."""
        executed, played = np.asarray(self.executed), []
        for (start, end, _, _), length in zip(self._played_windows(), self.predicted_lengths, strict=False):
            first, last = max(start, self.begin) - self.begin, min(end, self.end) - self.begin
            played.append(_window_stats(executed[first:last], self.recorded[first:last], length))
        return played


class PriorPlayer:
    """The library's priors in their mode, from wherever the replay stands: at each decision ``d = argmax p_d(d|s)``
    and ``z = squash(mean p_z(.|s, d))``, run until the skill stops itself (predicted progress or maximum length), for
    ``steps`` env steps in all (``player(obs) -> action``, ``None`` at the end). The deterministic policy PriorSAC
    starts from, on the data's own states (vector observations). ``prev_action``: the action executed before the
    replay's start (where its first skill starts, for libraries that read it; zero by default)."""

    def __init__(self, library: Any, steps: int, prev_action: np.ndarray | None = None) -> None:
        self.library, self.steps = library, steps
        self.prev_action = prev_action
        self.skills: list[int] = []
        self._obs: np.ndarray | None = None
        self._actions = self._run()

    def _decide(self) -> tuple[int, np.ndarray]:
        import torch as th

        model = self.library.model
        obs = th.as_tensor(np.asarray(self._obs, dtype=np.float32)[None])
        with th.no_grad():
            skill = int(model.skill_prior(obs).argmax(-1)[0])
            mean, _ = model.arg_prior(obs)
            z = model.config.squash(mean[0, skill]).numpy()
        self.skills.append(skill)
        return skill, z

    def _run(self) -> Any:
        library, done, last = self.library, 0, self.prev_action
        low, high = library.action_low, library.action_high
        while done < self.steps:
            skill, z = self._decide()
            prev = None if last is None else np.asarray(last)[None]
            if library.closed_loop:
                state = library.begin(skill, z[None], prev_action=prev)
                for _ in range(library.max_skill_len):
                    action, progress = library.advance(state, np.asarray(self._obs)[None])
                    done += 1
                    last = np.clip(action[0], low, high)
                    yield last
                    if done >= self.steps or (library.config.use_progress and progress[0] >= library.progress_threshold):
                        break
            else:
                actions, progress = library.decode(skill, z, prev_action=prev)
                for action in actions[0, : library.skill_length(progress[0])]:
                    done += 1
                    last = np.clip(action, low, high)
                    yield last
                    if done >= self.steps:
                        break

    def __call__(self, obs: np.ndarray) -> np.ndarray | None:
        self._obs = obs
        return next(self._actions, None)


def _play(env: Any, obs: np.ndarray, plan: Any) -> None:
    """Run ``plan`` in ``env`` from ``obs``: an array of actions, or a function ``obs -> action`` (``None`` to stop)."""
    if callable(plan):
        while (action := plan(obs)) is not None:
            obs = env.step(action)[0]
    else:
        for action in plan:
            env.step(action)


def replay(order: list[str], sim_state: np.ndarray, plan: Any, robot_noise: float, seed: int) -> int:
    """Subtasks of ``order`` completed when ``plan`` runs from ``sim_state``: an array of actions (open loop) or a
    function ``obs -> action`` (``None`` to stop) that sees every state (closed loop)."""
    from sb3_extract.envs.kitchen import KitchenTaskEnv

    env = KitchenTaskEnv(tasks=order, max_episode_steps=None, robot_noise_ratio=robot_noise)
    try:
        env.reset(seed=seed)
        _play(env, env.set_sim_state(sim_state), plan)
        return int(env.tasks_completed)
    finally:
        env.close()


def episode_seeds(dataset: Any) -> list[int]:
    """The env seed each episode was recorded with (Minari's episode metadata), or the episode index without one."""
    metadata = dataset.storage.get_episode_metadata(range(dataset.total_episodes))
    return [index if m.get("seed") is None else int(m["seed"]) for index, m in enumerate(metadata)]


def evaluate(library_path: str, dataset_path: str, extraction_path: str, episodes: int, robot_noise: float,
             z_source: str = "encoder") -> dict:
    """Replay the first ``episodes`` complete-order episodes; returns per-episode results and the means
    (``z_source``: the windows' arguments, see :func:`encode_windows`)."""
    import torch as th

    from sb3_extract.envs.kitchen import ALL_SUBTASKS
    from sb3_extract.envs.kitchen_data import load_kitchen_dataset
    from sb3_extract.library import SkillLibrary
    from sb3_extract.offline.extraction_io import load_extraction

    th.set_num_threads(1)
    library = SkillLibrary.load(library_path)
    dataset = load_kitchen_dataset(dataset_path)
    extraction = load_extraction(extraction_path)[0]
    by_episode: dict[int, list[Any]] = defaultdict(list)
    for segment in extraction.segments:
        by_episode[segment.trajectory].append(segment)
    if len(by_episode) != dataset.total_episodes:
        raise ValueError(f"{extraction_path} labels {len(by_episode)} trajectories but {dataset_path} has "
                         f"{dataset.total_episodes} episodes: pass the extraction made from this dataset")
    results: list[dict[str, Any]] = []
    windows: list[dict[str, float]] = []
    seeds = episode_seeds(dataset)
    for index, episode in enumerate(dataset.iterate_episodes()):
        if len(results) == episodes:
            break
        subtasks = [int(s) for s in dict.fromkeys(np.asarray(episode.infos["subtask"]).tolist()) if s >= 0]
        order = [ALL_SUBTASKS[s] for s in subtasks]
        actions = np.asarray(episode.actions, dtype=np.float32)
        segments = sorted(by_episode[index], key=lambda s: s.start)
        observations = np.asarray(episode.observations)
        if library.closed_loop:
            plan: Any = ClosedLoopPlayer(library, actions, segments, recorded_obs=observations, z_source=z_source)
        else:
            plan, stats = skill_plan(library, actions, segments, z_source, observations)
        sim_state = np.asarray(episode.infos["sim_state"][0])
        results.append({
            "episode": index, "order": order, "data": int(episode.infos["tasks_completed"][-1]),
            "raw": replay(order, sim_state, actions, robot_noise, seed=seeds[index]),
            "skills": replay(order, sim_state, plan, robot_noise, seed=seeds[index]),
        })
        windows.extend(plan.stats() if library.closed_loop else stats)
        print(json.dumps(results[-1]), flush=True)
    if not results:
        raise ValueError(f"{dataset_path} has no episodes to replay")
    summary = {key: float(np.mean([r[key] for r in results])) for key in ("data", "raw", "skills")}
    summary.update({key: float(np.mean([w[key] for w in windows]))
                    for key in ("abs_error", "drift", "predicted_length", "length")})
    return {"library": library_path, "closed_loop": library.closed_loop, "z_source": z_source, "episodes": len(results),
            "robot_noise": robot_noise, "summary": summary, "results": results}


def _runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """Contiguous runs ``(start, end, label)`` of non-negative labels."""
    runs, start = [], 0
    for t in range(1, len(labels) + 1):
        if t == len(labels) or labels[t] != labels[start]:
            if labels[start] >= 0:
                runs.append((start, t, int(labels[start])))
            start = t
    return runs


def _segments_by_episode(extraction_path: str) -> dict[int, list[Any]]:
    from sb3_extract.offline.extraction_io import load_extraction

    by_episode: dict[int, list[Any]] = defaultdict(list)
    for segment in load_extraction(extraction_path)[0].segments:
        by_episode[segment.trajectory].append(segment)
    return by_episode


class SubtaskEnvs:
    """One single-subtask kitchen per subtask, reused across replays (building a kitchen costs far more than a reset):
    ``start`` resets one to a recorded simulator state, ``run`` plays a plan from there and says whether the subtask
    is done."""

    def __init__(self, robot_noise: float) -> None:
        self.robot_noise = robot_noise
        self.envs: dict[str, Any] = {}

    def start(self, name: str, state: np.ndarray, seed: int) -> tuple[Any, np.ndarray]:
        from sb3_extract.envs.kitchen import KitchenTaskEnv

        if name not in self.envs:
            self.envs[name] = KitchenTaskEnv(tasks=[name], max_episode_steps=None, robot_noise_ratio=self.robot_noise)
        self.envs[name].reset(seed=seed)
        return self.envs[name], self.envs[name].set_sim_state(state)

    def run(self, name: str, state: np.ndarray, plan: Any, seed: int) -> bool:
        from sb3_extract.envs.kitchen import subtask_done

        env, obs = self.start(name, state, seed)
        _play(env, obs, plan)
        return bool(subtask_done(env.data.qpos, name))

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def subtask_stretches(envs: SubtaskEnvs, episode: Any) -> Iterator[tuple[str, int, int, list[str]]]:
    """The stretches of a recorded episode that a per-subtask replay attempts: ``(subtask, begin, end, done_before)``
    for each run of the episode's subtask labels, ``done_before`` the subtasks of the runs before it; a subtask that
    is already done at the recorded state where the expert started it is skipped (there is nothing to replay)."""
    from sb3_extract.envs.kitchen import ALL_SUBTASKS, subtask_done

    states = np.asarray(episode.infos["sim_state"])
    done_before: list[str] = []
    for begin, end, label in _runs(np.asarray(episode.infos["subtask"])[: len(episode.actions)]):
        name = ALL_SUBTASKS[label]
        after = list(done_before)
        done_before.append(name)
        if not subtask_done(envs.start(name, states[begin], 0)[0].data.qpos, name):
            yield name, begin, end, after


def subtask_attempts(library: Any, dataset: Any, by_episode: dict[int, list[Any]], indices: Sequence[int],
                     robot_noise: float, z_source: str = "encoder", priors: bool = True,
                     raw_results: dict[tuple[int, int], bool] | None = None) -> list[dict[str, Any]]:
    """The attempts of :func:`subtask_replay` for the episodes ``indices`` of a loaded ``dataset`` and ``library``:
    one dict per subtask attempt with the episode, the subtask, the subtasks done before it and the results ``raw``,
    ``skills`` (and ``priors`` with ``priors=True``). ``raw_results`` keeps the raw replays' results by
    ``(episode, start)`` between calls (they do not depend on the library)."""
    seeds = episode_seeds(dataset)
    raw_results = {} if raw_results is None else raw_results
    attempts: list[dict[str, Any]] = []
    envs = SubtaskEnvs(robot_noise)
    run = envs.run
    try:
        for index, episode in zip(indices, dataset.iterate_episodes(episode_indices=list(indices)), strict=True):
            actions = np.asarray(episode.actions, dtype=np.float32)
            segments = sorted(by_episode[index], key=lambda s: s.start)
            states = np.asarray(episode.infos["sim_state"])
            observations = np.asarray(episode.observations)
            if not library.closed_loop:
                plan, _ = skill_plan(library, actions, segments, z_source, observations)
            for name, begin, end, after in subtask_stretches(envs, episode):
                stretch = (ClosedLoopPlayer(library, actions, segments, begin, end, observations, z_source)
                           if library.closed_loop else plan[begin:end])
                seed = seeds[index] + begin
                if (index, begin) not in raw_results:
                    raw_results[(index, begin)] = run(name, states[begin], actions[begin:end], seed)
                attempt = {"episode": index, "subtask": name, "after": after, "raw": raw_results[(index, begin)],
                           "skills": run(name, states[begin], stretch, seed)}
                if priors:
                    attempt["priors"] = run(name, states[begin], PriorPlayer(
                        library, end - begin + library.max_skill_len, action_before(begin, actions, None)), seed)
                attempts.append(attempt)
    finally:
        envs.close()
    return attempts


def subtask_replay(library_path: str, dataset_path: str, extraction_path: str, episodes: int,
                   robot_noise: float, z_source: str = "encoder") -> dict[str, Any]:
    """Each subtask alone, from the recorded state where the expert started it: does the library's reconstruction of
    that stretch complete it (and do the recorded actions)? Isolates a skill's accuracy from the drift a whole-episode
    replay accumulates (a closed-loop library runs there as :class:`ClosedLoopPlayer` with ``begin`` / ``end``). And do
    the priors alone (:class:`PriorPlayer`, given the stretch's length plus one skill)? Per subtask: attempts, raw,
    skills and priors success rates; per attempt (``attempts``): the subtasks the episode had done before it (its
    context) and the three results."""
    import torch as th

    from sb3_extract.envs.kitchen_data import load_kitchen_dataset
    from sb3_extract.library import SkillLibrary

    th.set_num_threads(1)
    library = SkillLibrary.load(library_path)
    dataset = load_kitchen_dataset(dataset_path)
    indices = range(min(episodes, dataset.total_episodes))
    attempts = subtask_attempts(library, dataset, _segments_by_episode(extraction_path), indices, robot_noise, z_source)
    tally: dict[str, dict[str, int]] = defaultdict(lambda: {"attempts": 0, "raw": 0, "skills": 0, "priors": 0})
    for attempt in attempts:
        tally[attempt["subtask"]]["attempts"] += 1
        for key in ("raw", "skills", "priors"):
            tally[attempt["subtask"]][key] += attempt[key]
    per_subtask = {name: {"attempts": t["attempts"], **{key: t[key] / t["attempts"] for key in ("raw", "skills", "priors")}}
                   for name, t in sorted(tally.items())}
    return {"library": library_path, "episodes": len(indices), "per_subtask": per_subtask, "attempts": attempts}


def replay_validator(dataset_path: str, extraction_path: str, episodes: Sequence[int],
                     robot_noise: float = 0.01) -> Callable[[Any], dict[str, float]]:
    """A pretraining validator (``pretrain_library(validator=...)``): ``replay_miss``, the share of the subtasks that
    the recorded actions complete from their recorded starts in ``episodes`` and the library's skills do not
    (:func:`subtask_attempts`, without the priors; the raw replays run once)."""
    from sb3_extract.envs.kitchen_data import load_kitchen_dataset

    dataset = load_kitchen_dataset(dataset_path)
    by_episode = _segments_by_episode(extraction_path)
    raw_results: dict[tuple[int, int], bool] = {}

    def validate(library: Any) -> dict[str, float]:
        attempts = subtask_attempts(library, dataset, by_episode, episodes, robot_noise, priors=False,
                                    raw_results=raw_results)
        raw = [a for a in attempts if a["raw"]]
        if not raw:
            raise ValueError(f"The recorded actions complete no subtask in episodes {list(episodes)}: nothing to "
                             "validate on; pick other episodes")
        return {"replay_miss": 1.0 - sum(a["skills"] for a in raw) / len(raw)}

    return validate


def prior_rollouts(library_path: str, episodes: int, max_episode_steps: int = 280, seed: int = 0) -> dict[str, Any]:
    """Returns of the library's priors acting alone in the kitchen target task (``SkillPolicy.predict_prior``): sampled
    (``stochastic``) and their mode (``deterministic``), ``episodes`` each; the skill sequences of the deterministic
    episodes come along."""
    import gymnasium as gym
    import torch as th

    import sb3_extract
    from sb3_extract.algos.prior_sac.policies import SkillPolicy, skill_storage_space
    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    th.set_num_threads(1)
    library = SkillLibrary.load(library_path, device="cpu")
    env = SkillEnvWrapper(gym.make(sb3_extract.KITCHEN_TARGET_ENV_ID, max_episode_steps=max_episode_steps), library)
    policy = SkillPolicy(env.observation_space, skill_storage_space(library), lambda _: 0.0, library=library)
    th.manual_seed(seed)
    out: dict[str, Any] = {"episodes": episodes}
    try:
        for mode in ("stochastic", "deterministic"):
            returns, sequences = [], []
            for episode in range(episodes):
                obs, _ = env.reset(seed=seed + episode)
                done, total, skills = False, 0.0, []
                while not done:
                    action = policy.predict_prior(obs[None], deterministic=mode == "deterministic")[0]
                    skills.append(int(action[0]))
                    obs, reward, terminated, truncated, _ = env.step(action)
                    total += float(reward)
                    done = terminated or truncated
                returns.append(total)
                sequences.append(skills)
            out[mode] = {"mean": float(np.mean(returns)), "returns": returns}
            if mode == "deterministic":
                out[mode]["skills"] = sequences
    finally:
        env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True, help="skill library folder")
    parser.add_argument("--dataset", required=True, help="kitchen Minari dataset folder")
    parser.add_argument("--extraction", required=True, help="extraction folder of that dataset")
    parser.add_argument("--episodes", type=int, default=10, help="episodes to replay")
    parser.add_argument("--prior-episodes", type=int, default=0,
                        help="also run the priors alone for this many episodes per mode (0: skip)")
    parser.add_argument("--robot-noise", type=float, default=0.01, help="robot_noise_ratio of the replay env")
    parser.add_argument("--per-subtask", action="store_true",
                        help="also replay each subtask alone from the recorded state where it starts")
    parser.add_argument("--z-source", choices=("encoder", "prior"), default="encoder",
                        help="the windows' arguments: the encoder's (the data's own) or the argument prior's mean at "
                             "each window's recorded first state (the data's skills with the priors' arguments)")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.prior_episodes < 0:
        raise SystemExit("--episodes must be >= 1 and --prior-episodes >= 0")
    os.environ.setdefault("MUJOCO_GL", "egl")
    out = evaluate(args.library, args.dataset, args.extraction, args.episodes, args.robot_noise, args.z_source)
    s = out["summary"]
    how = "closed loop, along the replayed states" if out["closed_loop"] else "open loop"
    how += ", arguments from the prior" if args.z_source == "prior" else ""
    print(f"subtasks completed of 4, mean over {out['episodes']} episodes: data {s['data']:.2f}, raw replay "
          f"{s['raw']:.2f}, skill reconstruction {s['skills']:.2f}; decoder {how}: |error| {s['abs_error']:.3f} "
          f"per action dim, drift {s['drift']:.2f} per window, length {s['predicted_length']:.1f} predicted vs "
          f"{s['length']:.1f}")
    if args.per_subtask:
        out["subtasks"] = subtask_replay(args.library, args.dataset, args.extraction, args.episodes, args.robot_noise,
                                         args.z_source)
        for name, t in out["subtasks"]["per_subtask"].items():
            print(f"{name}: alone from its recorded start, {t['attempts']} attempts: raw {t['raw']:.2f}, "
                  f"skills {t['skills']:.2f}, priors alone (mode) {t['priors']:.2f}")
    if args.prior_episodes:
        out["priors"] = prior_rollouts(args.library, args.prior_episodes)
        p = out["priors"]
        print(f"priors alone, mean return over {p['episodes']} episodes: {p['stochastic']['mean']:.2f} sampled, "
              f"{p['deterministic']['mean']:.2f} mode")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
