"""The robosuite env adapter, the scripted experts, the LIBERO-layout HDF5 demos and the LIBERO adapter's errors.

robosuite Lift runs at about 70 steps/s without a camera and 15-30 with one on our 2-core machines: every test
takes a few steps only, and the envs are built once per module.
"""

import json
import shutil
import sys

import gymnasium as gym
import h5py
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

pytest.importorskip("robosuite", reason="needs the 'robosuite' extra")

from sb3_extract.envs.experts.robosuite_experts import make_expert, run_episode  # noqa: E402
from sb3_extract.envs.robosuite_data import IMAGE_KEY, generate_demos, load_robosuite_hdf5  # noqa: E402
from sb3_extract.envs.robosuite_env import ROBOSUITE_ENV_IDS, RobosuiteEnv, register_robosuite_envs  # noqa: E402
from sb3_extract.nets import obs_spec_from_space  # noqa: E402
from sb3_extract.offline.datasets import load_hdf5  # noqa: E402

LANG = np.linspace(-1, 1, 384, dtype=np.float32)


@pytest.fixture(scope="module")
def state_env():
    env = RobosuiteEnv("Lift", obs_keys=("state",), seed=0)
    yield env
    env.close()


@pytest.fixture(scope="module")
def pixel_env():
    env = RobosuiteEnv("Lift", obs_keys=("image", "state", "language"), language_embedding=LANG, seed=0)
    yield env
    env.close()


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "lift.hdf5"
    info = generate_demos(path, task="Lift", n_demos=2, seed=0, instruction="lift the red cube", max_steps=80)
    return path, info


def test_state_env_api(state_env):
    env = state_env
    assert env.observation_space == gym.spaces.Box(-np.inf, np.inf, (19,), np.float32)
    assert env.action_space.shape == (7,) and np.all(env.action_space.low == -1)
    first, info = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    other, _ = env.reset(seed=4)
    np.testing.assert_array_equal(first, again)  # reset(seed) re-seeds robosuite's placement
    assert not np.allclose(first[-10:-7], other[-10:-7])  # another seed, another cube position
    assert info == {"is_success": False} and env.observation_space.contains(first)
    obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    assert obs.dtype == np.float32 and reward == 0.0 and not terminated and not truncated and info["is_success"] is False
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(7, np.nan))
    check_env(env)  # SB3's checker: spaces, dtypes, seeded resets


def test_truncation_and_bad_arguments():
    env = RobosuiteEnv("Lift", max_episode_steps=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))
    env.reset(seed=0)
    assert env.step(np.zeros(7))[3] is False
    assert env.step(np.zeros(7))[3] is True
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))
    env.close()
    with pytest.raises(ValueError, match="obs_keys"):
        RobosuiteEnv("Lift", obs_keys=("depth",))
    with pytest.raises(ValueError, match="observes nothing"):
        RobosuiteEnv("Lift", obs_keys=("language",))


def test_pixel_dict_env(pixel_env):
    env = pixel_env
    space = env.observation_space
    assert isinstance(space, gym.spaces.Dict) and sorted(space.spaces) == ["image", "language", "state"]
    assert space["image"].shape == (6, 84, 84) and space["image"].dtype == np.uint8
    assert obs_spec_from_space(space)["keys"]["language"] == {"type": "vector", "shape": [384]}
    obs, _ = env.reset(seed=0)
    assert space.contains(obs)
    np.testing.assert_array_equal(obs["image"][:3], obs["image"][3:])  # the stack starts with copies of frame 0
    np.testing.assert_array_equal(obs["language"], LANG)
    obs1, *_ = env.step(np.array([0, 0, 1.0, 0, 0, 0, -1]))  # move up: the picture changes
    np.testing.assert_array_equal(obs1["image"][:3], obs["image"][3:])  # oldest first
    assert np.abs(obs1["image"][3:].astype(int) - obs1["image"][:3]).sum() > 0
    # upright: the white table fills the bottom of agentview, the dark robot base and background the top
    frame = obs1["image"][3:].astype(float)
    assert frame[:, -20:].mean() > frame[:, :20].mean() + 20


def test_lift_expert_succeeds(state_env):
    expert = make_expert("Lift", seed=0)
    for seed in (0, 1):
        result = run_episode(state_env, expert, seed=seed, max_steps=80)
        assert result["success"], f"scripted Lift failed for seed {seed} in phase {expert.phase}"
        assert result["actions"].shape == (result["steps"], 7) and np.abs(result["actions"]).max() <= 1
        assert result["states"].shape[0] == result["steps"]
    with pytest.raises(ValueError, match="No scripted expert"):
        make_expert("Door")


@pytest.mark.parametrize("task", ["Stack", "PickPlaceCan"])
def test_other_experts_succeed(task):
    env = RobosuiteEnv(task, seed=0)
    try:
        result = run_episode(env, make_expert(task, seed=0), seed=0, max_steps=200)
    finally:
        env.close()
    assert result["success"] and result["steps"] < 200


def test_demos_load_and_match_the_env(demo_file, pixel_env):
    path, info = demo_file
    assert info["n_demos"] == 2 and info["total_steps"] > 0
    assert not list(path.parent.glob("*.tmp"))
    dataset = load_robosuite_hdf5(path)
    try:
        assert len(dataset) == 2 and dataset.obs_dim == 19 and dataset.act_dim == 7
        traj = dataset[0]
        assert traj.language == "lift the red cube"  # read from data.attrs['problem_info']
        assert traj.images.shape == (len(traj), 84, 84, 3)
        assert traj.terminations[-1] and not traj.terminations[:-1].any()
        # the loader's (flipped) frames and vectors are exactly the env's observations after the same reset
        obs, _ = pixel_env.reset(seed=0)
        np.testing.assert_array_equal(obs["image"][3:].transpose(1, 2, 0), traj.images[0])
        np.testing.assert_array_equal(obs["state"], traj.observations[0])
        # replaying the recorded actions reproduces the recorded observations
        for t in range(5):
            obs, *_ = pixel_env.step(traj.actions[t])
        np.testing.assert_allclose(obs["state"], traj.observations[5], atol=1e-5)
        # recorded simulator states re-create the scene (sensors are sampled within the control period: ~1e-3)
        obs = pixel_env.set_sim_state(traj.states[10])
        np.testing.assert_allclose(obs["state"], traj.observations[10], atol=5e-3)
        assert np.abs(obs["image"][3:].transpose(1, 2, 0).astype(float) - traj.images[10]).mean() < 3
        with pytest.raises(ValueError, match="Simulator state has shape"):
            pixel_env.set_sim_state(traj.states[10][:-1])
        with h5py.File(path) as file:
            raw_frame = file["data/demo_0/obs"][IMAGE_KEY][0]
            assert json.loads(file["data"].attrs["problem_info"])["language_instruction"] == "lift the red cube"
        np.testing.assert_array_equal(raw_frame[::-1], traj.images[0])  # stored upside down, as LIBERO's
    finally:
        dataset.close()


def test_bad_hdf5_names_demo_and_key(demo_file, tmp_path):
    path, _ = demo_file
    broken = tmp_path / "broken.hdf5"
    shutil.copy(path, broken)
    with h5py.File(broken, "a") as file:
        del file["data/demo_1/obs/robot0_eef_pos"]
    with pytest.raises(ValueError, match=r"demo_1.*robot0_eef_pos"):
        load_robosuite_hdf5(broken)
    shutil.copy(path, broken)
    with h5py.File(broken, "a") as file:
        actions = file["data/demo_0/actions"][:-1]
        del file["data/demo_0/actions"]
        file["data/demo_0/actions"] = actions
    with pytest.raises(ValueError, match="demo_0"):
        load_hdf5(broken, obs_keys=["robot0_eef_pos"])
    with pytest.raises(FileExistsError):
        generate_demos(path, n_demos=1)


def test_registration_and_missing_robosuite(monkeypatch):
    register_robosuite_envs()
    for env_id in ROBOSUITE_ENV_IDS:
        assert gym.spec(env_id).entry_point == "sb3_extract.envs.robosuite_env:RobosuiteEnv"
    env = gym.make("sb3_extract/RobosuiteLift-v0")
    assert env.spec.max_episode_steps == 150 and env.observation_space.shape == (19,)
    env.close()
    monkeypatch.setitem(sys.modules, "robosuite", None)
    with pytest.raises(ImportError, match=r"sb3-extract\[robosuite\]"):
        RobosuiteEnv("Lift")
