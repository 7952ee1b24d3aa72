from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv

from sb3_extract import SkillEnvWrapper
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import flatten_skill_action, unflatten_skill_action


class CountingEnv(gym.Env):
    """Reward r_t = t + 1; terminates after ``terminate_at`` steps; records executed actions."""

    def __init__(self, terminate_at: int = 1000, truncate_at: int = 1000) -> None:
        self.observation_space = spaces.Box(-1, 1, (3,), dtype=np.float32)
        self.action_space = spaces.Box(-1, 1, (2,), dtype=np.float32)
        self.terminate_at, self.truncate_at = terminate_at, truncate_at
        self.actions: list[np.ndarray] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(3, dtype=np.float32), {}

    def step(self, action):
        self.actions.append(np.array(action))
        self.t += 1
        info: dict[str, Any] = {"t": self.t, "is_success": self.t == self.terminate_at}
        return np.zeros(3, dtype=np.float32), float(self.t), self.t >= self.terminate_at, self.t >= self.truncate_at, info


def set_progress(library, bias: float):
    """Make the decoder's progress head predict roughly ``bias`` at every step (weights zeroed)."""
    head = library.model.decoder.progress_head
    with th.no_grad():
        head.weight.zero_()
        head.bias.fill_(bias)


def make(env, max_len=6, decoder="open_loop", start_from_previous_action=False, **kwargs):
    library = make_tiny_library(env.observation_space, env.action_space, n_skills=3, z_dim=2, max_len=max_len,
                                decoder=decoder, start_from_previous_action=start_from_previous_action)
    return SkillEnvWrapper(env, library, **kwargs), library


DECODERS = pytest.mark.parametrize("decoder", ["open_loop", "closed_loop"])


@DECODERS
def test_action_space_and_max_length_stop(decoder):
    wrapped, library = make(CountingEnv(), decoder=decoder)
    set_progress(library, 0.0)  # never reaches the threshold -> runs max_len steps
    assert wrapped.action_space == spaces.Dict(skill=spaces.Discrete(3), arg=spaces.Box(-2, 2, (2,), np.float32))
    wrapped.reset(seed=0)
    _, reward, terminated, truncated, info = wrapped.step({"skill": 1, "arg": np.zeros(2, np.float32)})
    assert info["skill_steps"] == 6
    assert reward == pytest.approx(sum(range(1, 7)))
    assert not terminated and not truncated


@DECODERS
def test_progress_stop_after_first_step(decoder):
    wrapped, library = make(CountingEnv(), decoder=decoder)
    set_progress(library, 1.0)  # first step already reaches the threshold
    wrapped.reset(seed=0)
    _, reward, _, _, info = wrapped.step(np.array([2, 0.5, -0.5], dtype=np.float32))
    assert info["skill_steps"] == 1 and reward == 1.0 and info["skill"] == 2


def test_discounted_return_and_open_loop_actions():
    env = CountingEnv()
    wrapped, library = make(env, gamma=0.5)
    set_progress(library, 0.0)
    wrapped.reset(seed=0)
    z = np.array([0.3, -0.7], dtype=np.float32)
    _, _, _, _, info = wrapped.step({"skill": 0, "arg": z})
    assert info["discounted_return"] == pytest.approx(sum(0.5**t * (t + 1) for t in range(6)))
    decoded, _ = library.decode(0, z[None])
    np.testing.assert_allclose(np.stack(env.actions), np.clip(decoded[0], -1, 1), rtol=1e-6)


class StateEnv(CountingEnv):
    """CountingEnv whose observation changes every step and is recorded."""

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        self.observations = [self._obs()]
        return self.observations[-1], info

    def _obs(self):
        return np.array([np.sin(self.t), np.cos(0.7 * self.t), 0.1 * self.t], dtype=np.float32)

    def step(self, action):
        _, reward, terminated, truncated, info = super().step(action)
        self.observations.append(self._obs())
        return self.observations[-1], reward, terminated, truncated, info


def test_closed_loop_actions_are_the_training_pass_on_the_states_met():
    # the wrapper's per-step closed-loop actions equal the decoder's training forward pass on the same states
    env = StateEnv()
    wrapped, library = make(env, decoder="closed_loop")
    set_progress(library, 0.0)
    wrapped.reset(seed=0)
    z = np.array([0.8, -1.1], dtype=np.float32)
    _, _, _, _, info = wrapped.step({"skill": 1, "arg": z})
    assert info["skill_steps"] == 6
    states = th.as_tensor(np.stack(env.observations[:6]))[None]  # the state before each action
    with th.enable_grad():
        trained, _ = library.model.decoder(th.as_tensor(z)[None], th.tensor([1]), 6, step_obs=states)
    assert np.abs(np.stack(env.actions) - np.clip(trained[0].detach().numpy(), -1, 1)).max() < 1e-5
    with pytest.raises(ValueError, match="closed-loop"):
        wrapped.decode(1, z)


def test_executed_actions_are_the_free_running_training_pass():
    # what the loss trains for (z, d) is exactly what the wrapper executes for them (default: free-running decoder)
    env = CountingEnv()
    wrapped, library = make(env)
    set_progress(library, 0.0)
    assert library.config.decoder_training == "free_running" and library.config.autoregressive
    wrapped.reset(seed=0)
    z = np.array([1.2, -0.4], dtype=np.float32)
    wrapped.step({"skill": 2, "arg": z})
    decoder = library.model.decoder
    with th.enable_grad():
        trained, _ = decoder(th.as_tensor(z)[None], th.tensor([2]), library.config.max_len)
    expected = np.clip(trained[0].detach().numpy(), -1, 1)
    assert np.abs(np.stack(env.actions) - expected).max() < 1e-5


@DECODERS
def test_skills_start_from_the_last_executed_action(decoder):
    # start_from_previous_action: each skill's first fed-back action is the low-level action executed before it,
    # zero after reset, as the library was trained on the recorded action before each window
    env = StateEnv()
    wrapped, library = make(env, decoder=decoder, start_from_previous_action=True)
    assert library.uses_previous_action
    set_progress(library, 0.0)
    z = [np.array([0.8, -1.1], dtype=np.float32), np.array([-0.5, 0.9], dtype=np.float32)]
    for episode in range(2):
        wrapped.reset(seed=0)
        env.actions.clear()
        wrapped.step({"skill": 1, "arg": z[0]})
        wrapped.step({"skill": 2, "arg": z[1]})
        states = th.as_tensor(np.stack(env.observations[:12]))
        previous = [th.zeros(1, 2), th.as_tensor(env.actions[5], dtype=th.float32)[None]]
        for k, (skill, part) in enumerate([(1, slice(0, 6)), (2, slice(6, 12))]):
            step_obs = states[part][None] if decoder == "closed_loop" else None
            expected, _ = library.model.decoder(th.as_tensor(z[k])[None], th.tensor([skill]), 6, step_obs=step_obs,
                                                prev_action=previous[k])
            executed = np.stack(env.actions[part])
            assert np.abs(executed - np.clip(expected[0].numpy(), -1, 1)).max() < 1e-5, (episode, k)
    # set after restoring a state mid-episode: the next skill starts from it
    assert np.array_equal(wrapped.last_low_action, env.actions[-1])
    wrapped.last_low_action = env.actions[5]
    np.testing.assert_array_equal(wrapped.last_low_action, env.actions[5])
    with pytest.raises(ValueError, match="last_low_action must be"):
        wrapped.last_low_action = np.zeros(3)
    # the second skill really depends on it: from zero it would act differently
    from_zero, _ = library.model.decoder(th.as_tensor(z[1])[None], th.tensor([2]), 6,
                                         step_obs=states[6:12][None] if decoder == "closed_loop" else None)
    assert np.abs(np.stack(env.actions[6:12]) - np.clip(from_zero[0].numpy(), -1, 1)).max() > 1e-4


def test_argument_round_trip_from_encoder_through_the_wrapper():
    # encoder -> z (squashed into the action space) -> Dict action -> wrapper -> decoder: nothing is clipped or changed
    env = CountingEnv()
    wrapped, library = make(env)
    set_progress(library, 0.0)
    windows = th.randn(4, 6, 2) * 3.0
    mask = th.ones(4, 6, dtype=th.bool)
    skills = th.tensor([0, 1, 2, 0])
    z = library.model.encode(windows, mask, skills).numpy()
    mean, _ = library.model.encoder(windows, mask, skills)
    np.testing.assert_allclose(z, library.z_max * np.tanh(mean.numpy() / library.z_max), rtol=1e-6)
    assert wrapped.action_space["arg"].contains(z[0]) and np.all(np.abs(z) < library.z_max)
    for row in range(4):
        skill, parsed = wrapped.parse_action({"skill": int(skills[row]), "arg": z[row]})
        np.testing.assert_array_equal(parsed, z[row])
        wrapped.reset(seed=0)
        env.actions.clear()
        wrapped.step({"skill": skill, "arg": z[row]})
        decoded, _ = library.decode(skill, z[row][None])
        np.testing.assert_allclose(np.stack(env.actions), np.clip(decoded[0], -1, 1), rtol=1e-6)


@pytest.mark.parametrize("bias,steps", [(0.999, 6), (1.0, 1)])
def test_default_stop_rule_is_progress_one(bias, steps):
    # the authors' rule: stop once the predicted progress reaches 1.0 (0.1 stopped at 0.9), else after max_len steps
    wrapped, library = make(CountingEnv())
    assert library.progress_threshold == 1.0 and wrapped.progress_threshold == 1.0
    set_progress(library, bias)
    wrapped.reset(seed=0)
    _, _, _, _, info = wrapped.step({"skill": 0, "arg": np.zeros(2, np.float32)})
    assert info["skill_steps"] == steps


@pytest.mark.parametrize("terminate_at,truncate_at", [(3, 1000), (1000, 2)])
@DECODERS
def test_episode_end_inside_skill_stops_at_once(terminate_at, truncate_at, decoder):
    wrapped, library = make(CountingEnv(terminate_at, truncate_at), decoder=decoder)
    set_progress(library, 0.0)
    wrapped.reset(seed=0)
    _, reward, terminated, truncated, info = wrapped.step({"skill": 0, "arg": np.zeros(2, np.float32)})
    steps = min(terminate_at, truncate_at)
    assert info["skill_steps"] == steps
    assert reward == pytest.approx(sum(range(1, steps + 1)))
    assert terminated == (terminate_at <= truncate_at) and truncated == (truncate_at <= terminate_at)
    assert info["t"] == steps and info["is_success"] == (terminate_at == steps)  # last low-level info forwarded


@DECODERS
def test_monitor_episode_statistics_are_in_env_steps(decoder):
    env = Monitor(CountingEnv(terminate_at=10))
    wrapped, library = make(env, decoder=decoder)
    set_progress(library, 0.0)
    wrapped.reset(seed=0)
    done, infos = False, {}
    while not done:
        _, _, terminated, truncated, infos = wrapped.step({"skill": 0, "arg": np.zeros(2, np.float32)})
        done = terminated or truncated
    assert infos["episode"]["l"] == 10
    assert infos["episode"]["r"] == pytest.approx(sum(range(1, 11)))


@pytest.mark.parametrize(
    "action,match",
    [
        (np.zeros(4, np.float32), "shape"),
        ({"skill": 3, "arg": np.zeros(2, np.float32)}, "out of range"),
        ({"skill": -1, "arg": np.zeros(2, np.float32)}, "out of range"),
        ({"skill": 0, "arg": np.array([np.nan, 0.0], np.float32)}, "NaN"),
        ({"skill": 0, "arg": np.zeros(3, np.float32)}, "shape"),
        ({"skil": 0, "arg": np.zeros(2, np.float32)}, "keys"),
        (np.array([0.5, 0.0, 0.0], np.float32), "integer"),
    ],
)
def test_bad_actions_rejected_before_execution(action, match):
    env = CountingEnv()
    wrapped, _ = make(env)
    wrapped.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        wrapped.step(action)
    assert env.actions == []  # nothing was executed


def test_env_mismatch_rejected():
    lib_env = CountingEnv()
    library = make_tiny_library(lib_env.observation_space, lib_env.action_space)
    with pytest.raises(ValueError, match="action space"):
        SkillEnvWrapper(_with_action_dim(3), library)
    with pytest.raises(ValueError, match="Observation space"):
        SkillEnvWrapper(PointGoalEnv(), library)  # 4-d observations, library expects 3-d


def _with_action_dim(dim):
    env = CountingEnv()
    env.action_space = spaces.Box(-1, 1, (dim,), dtype=np.float32)
    return env


@DECODERS
def test_check_env_passes(decoder):
    wrapped, _ = make(PointGoalEnv(), decoder=decoder)
    gym_check_env(wrapped, skip_render_check=True)
    sb3_check_env(wrapped, warn=False)


def test_flat_action_helpers_round_trip():
    flat = flatten_skill_action(np.array([2, 0]), np.array([[0.1, 0.2], [0.3, 0.4]]))
    assert flat.shape == (2, 3)
    skill, z = unflatten_skill_action(flat)
    np.testing.assert_array_equal(skill, [2, 0])
    np.testing.assert_allclose(z, [[0.1, 0.2], [0.3, 0.4]], rtol=1e-6)


def test_library_path_works_with_subproc_vec_env(tmp_path):
    env = PointGoalEnv()
    library = make_tiny_library(env.observation_space, env.action_space)
    path = library.save(tmp_path / "lib")
    vec_env = make_vec_env(PointGoalEnv, n_envs=2, wrapper_class=SkillEnvWrapper, wrapper_kwargs=dict(library=str(path)),
                           vec_env_cls=SubprocVecEnv, vec_env_kwargs=dict(start_method="spawn"))
    try:
        vec_env.reset()
        _, rewards, _, infos = vec_env.step(np.array([[0, 0.0, 0.0], [1, 0.5, 0.5]], dtype=np.float32))
        assert rewards.shape == (2,)
        assert all(1 <= info["skill_steps"] <= 5 for info in infos)
    finally:
        vec_env.close()
