import gymnasium as gym
import mujoco
import numpy as np
import pytest

from sb3_extract.envs.kitchen import (
    KITCHEN_TARGET_ENV_ID,
    SUBTASK_GOALS,
    SUBTASK_INDICES,
    TARGET_TASKS,
    KitchenTaskEnv,
    register_envs,
    subtask_done,
    validate_tasks,
)


def _complete(env: KitchenTaskEnv, task: str) -> None:
    # put a subtask's joints at their goal (the doors and knobs stay where they are put)
    env.data.qpos[SUBTASK_INDICES[task]] = SUBTASK_GOALS[task]
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)


def test_spaces_and_reset():
    env = KitchenTaskEnv()
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == (59,) and obs.shape == (59,)
    assert env.action_space.shape == (9,)
    assert info["tasks_completed"] == 0 and info["is_success"] is False
    assert env.tasks == TARGET_TASKS
    # goals are read from gymnasium-robotics' code, not its docs (the microwave goal is -0.75 there)
    assert SUBTASK_GOALS["microwave"][0] == pytest.approx(-0.75)
    assert env.get_sim_state().shape == (396,)


def test_ordered_reward_and_termination():
    env = KitchenTaskEnv(max_episode_steps=None)
    env.reset(seed=0)
    zero = np.zeros(9)
    # out of order: the bottom burner alone earns nothing
    _complete(env, "bottom burner")
    _, reward, terminated, _, info = env.step(zero)
    assert reward == 0.0 and info["tasks_completed"] == 0 and not terminated
    # microwave then kettle: the burner still holds, so it counts when its turn comes (3 in one step)
    _complete(env, "microwave")
    _complete(env, "kettle")
    _, reward, terminated, _, info = env.step(zero)
    assert reward == 3.0 and info["tasks_completed"] == 3 and not terminated and not info["is_success"]
    _complete(env, "light switch")
    _, reward, terminated, truncated, info = env.step(zero)
    assert reward == 1.0 and terminated and not truncated and info["is_success"]


def test_one_subtask_counts_once():
    env = KitchenTaskEnv(max_episode_steps=None)
    env.reset(seed=0)
    _complete(env, "microwave")
    rewards = [env.step(np.zeros(9))[1] for _ in range(3)]
    assert rewards == [1.0, 0.0, 0.0]


def test_truncation():
    env = KitchenTaskEnv(max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(9))[3] for _ in range(3)]
    assert flags == [False, False, True]


@pytest.mark.parametrize(
    "tasks",
    [("microwave", "toaster"), ("kettle", "kettle"), (), ("hinge cabinet", "slide cabinet"), "microwave"],
)
def test_bad_tasks(tasks):
    with pytest.raises(ValueError):
        KitchenTaskEnv(tasks=tasks)


def test_slide_before_hinge_is_allowed():
    assert validate_tasks(("slide cabinet", "hinge cabinet")) == ("slide cabinet", "hinge cabinet")


def test_register_twice_and_make():
    register_envs()
    register_envs()
    env = gym.make(KITCHEN_TARGET_ENV_ID)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (59,) and isinstance(env.unwrapped, KitchenTaskEnv)
    env.close()


def test_sim_state_round_trip():
    env = KitchenTaskEnv()
    env.reset(seed=0)
    state = env.get_sim_state()
    qpos = env.data.qpos.copy()
    for _ in range(3):
        env.step(np.full(9, 0.5))
    assert not np.allclose(env.data.qpos, qpos)
    env.set_sim_state(state)
    np.testing.assert_array_equal(env.data.qpos, qpos)
    with pytest.raises(ValueError):
        env.set_sim_state(state[:10])


def test_dict_observation():
    env = KitchenTaskEnv(tasks=("microwave", "light switch"), obs_type="dict")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["desired_goal"].shape == (3,)
    _complete(env, "microwave")
    assert subtask_done(env.data.qpos, "microwave")
