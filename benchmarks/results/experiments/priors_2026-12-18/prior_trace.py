"""Trace the priors' mode (skill_replay.PriorPlayer) from recorded subtask starts: per decision the skill and the
steps it ran, beside the data's segments over the same stretch. argv: DATA EXTRACTION LIBRARY SUBTASK [EPISODES]

Environment: THRESHOLD=T overrides the library's stop threshold; AFTER=a,b keeps only the attempts whose episode did
exactly those subtasks before (AFTER=- : none); SKILLS=data takes each decision's skill from the data's label at the
current step of the stretch instead of the skill prior (the argument prior's mean and the skill's own stop as before);
STOP=data (closed loop, with SKILLS=data) also ends each skill where the data's segment ends, not on its progress;
ZOBS=recorded (with SKILLS=data) gives the argument prior the recorded observation of the step instead of the live one,
ZOBS=recorded_qvel the live one with the robot's joint velocities (obs[9:18]) from the recorded one, ZOBS=live_qvel
the recorded one with the live joint velocities, ZOBS=recorded_noise:S the recorded one with Gaussian noise of standard
deviation S added to its joint velocities. The mean |live - recorded| joint velocity at the decisions is printed last.
A library with start_from_previous_action starts the stretch's first
skill from the recorded action before it and every later one from the last action executed."""
import os
import sys
from collections import defaultdict

import numpy as np

sys.path.insert(0, "benchmarks")
import skill_replay as replay  # noqa: E402

from sb3_extract.envs.kitchen import ALL_SUBTASKS, KitchenTaskEnv, subtask_done  # noqa: E402
from sb3_extract.envs.kitchen_data import load_kitchen_dataset  # noqa: E402
from sb3_extract.library import SkillLibrary  # noqa: E402
from sb3_extract.offline.extraction_io import load_extraction  # noqa: E402

data, extraction, lib_path, target = sys.argv[1:5]
after_filter = os.environ.get("AFTER")
data_skills = os.environ.get("SKILLS") == "data"
data_stops = os.environ.get("STOP") == "data"
z_obs = os.environ.get("ZOBS", "live")
QVEL = slice(9, 18)
QVEL_GAPS: list = []
NOISE_RNG = np.random.default_rng(0)


class DataSkillPlayer(replay.PriorPlayer):
    """The priors' player with each decision's skill from the data's per-step labels of the stretch."""

    def __init__(self, library, steps, labels, recorded_obs, prev_action=None):
        self.labels, self.recorded_obs, self.step = labels, recorded_obs, 0
        super().__init__(library, steps, prev_action)

    def __call__(self, obs):
        action = super().__call__(obs)
        self.step += action is not None
        return action

    def _decide(self):
        skill, _ = super()._decide()
        skill = int(self.labels[min(self.step, len(self.labels) - 1)])
        self.skills[-1] = skill
        import torch as th

        with th.no_grad():
            recorded = self.recorded_obs[min(self.step, len(self.recorded_obs) - 1)]
            QVEL_GAPS.append(np.abs(np.asarray(self._obs)[QVEL] - recorded[QVEL]).mean())
            obs = np.array(recorded if z_obs in ("recorded", "live_qvel") or z_obs.startswith("recorded_noise")
                           else self._obs, dtype=np.float32)
            if z_obs.startswith("recorded_noise:"):
                obs[QVEL] += NOISE_RNG.normal(0.0, float(z_obs.split(":")[1]), QVEL.stop - QVEL.start)
            if z_obs == "recorded_qvel":
                obs[QVEL] = recorded[QVEL]
            elif z_obs == "live_qvel":
                obs[QVEL] = np.asarray(self._obs)[QVEL]
            mean, _ = self.library.model.arg_prior(th.as_tensor(np.asarray(obs, dtype=np.float32)[None]))
        return skill, self.library.model.config.squash(mean[0, skill]).numpy()

    def _run(self):
        if not data_stops:
            yield from super()._run()
            return
        low, high, last = self.library.action_low, self.library.action_high, self.prev_action
        starts = [0] + [t for t in range(1, len(self.labels)) if self.labels[t] != self.labels[t - 1]] + [len(self.labels)]
        for a, b in zip(starts, starts[1:], strict=False):
            for offset in range(a, b, self.library.max_skill_len):  # the data's windows of this segment
                skill, z = self._decide()
                state = self.library.begin(skill, z[None], prev_action=None if last is None else last[None])
                for _ in range(offset, min(offset + self.library.max_skill_len, b)):
                    action, _ = self.library.advance(state, np.asarray(self._obs)[None])
                    last = np.clip(action[0], low, high)
                    yield last


episodes = int(sys.argv[5]) if len(sys.argv) > 5 else 12
library = SkillLibrary.load(lib_path)
library.progress_threshold = float(os.environ.get("THRESHOLD", library.progress_threshold))
dataset = load_kitchen_dataset(data)
segs = defaultdict(list)
for s in load_extraction(extraction)[0].segments:
    segs[s.trajectory].append(s)
seeds = replay.episode_seeds(dataset)
tally = []
env = KitchenTaskEnv(tasks=[target], max_episode_steps=None, robot_noise_ratio=0.01)
for index, ep in enumerate(dataset.iterate_episodes()):
    if index == episodes:
        break
    sub = np.asarray(ep.infos["subtask"])[: len(ep.actions)]
    states = np.asarray(ep.infos["sim_state"])
    for begin, end, label in replay._runs(sub):
        if ALL_SUBTASKS[label] != target:
            continue
        before = [ALL_SUBTASKS[k] for k in dict.fromkeys(sub[:begin].tolist()) if k >= 0]
        if after_filter is not None and ",".join(before) != ("" if after_filter == "-" else after_filter):
            continue
        data_segs = [(max(s.start, begin) - begin, min(s.end, end) - begin, s.skill)
                     for s in sorted(segs[index], key=lambda s: s.start) if s.end > begin and s.start < end]
        env.reset(seed=seeds[index] + begin)
        obs = env.set_sim_state(states[begin])
        if data_skills:
            labels = np.full(end - begin + library.max_skill_len, -1)
            for a, b, k in data_segs:
                labels[a:b] = k
            labels[end - begin:] = labels[end - begin - 1]
            recorded = np.asarray(ep.observations, dtype=np.float32)[begin:end]
            player = DataSkillPlayer(library, end - begin + library.max_skill_len, labels, recorded,
                                     replay.action_before(begin, np.asarray(ep.actions, dtype=np.float32), None))
        else:
            player = replay.PriorPlayer(library, end - begin + library.max_skill_len,
                                        replay.action_before(begin, np.asarray(ep.actions, dtype=np.float32), None))
        steps, starts = 0, []
        while (action := player(obs)) is not None:
            if len(player.skills) > len(starts):
                starts.append(steps)
            obs = env.step(action)[0]
            steps += 1
        runs = [(k, b - a) for k, a, b in zip(player.skills, starts, starts[1:] + [steps], strict=True)]
        tally.append(subtask_done(env.data.qpos, target))
        print(f"ep {index} {target} {end - begin} steps, done {subtask_done(env.data.qpos, target)}: "
              f"data {[(k, b - a) for a, b, k in data_segs]} priors {runs}")
print(f"{target}: priors' mode from the recorded starts, threshold {library.progress_threshold}: "
      f"{np.mean(tally):.2f} of {len(tally)}")
if QVEL_GAPS:
    print(f"mean |live - recorded| joint velocity at the {len(QVEL_GAPS)} decisions: {np.mean(QVEL_GAPS):.3f}")
