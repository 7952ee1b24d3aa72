"""Trajectory datasets: Minari, robomimic/LIBERO HDF5 and npz loaders on tiny generated files; validation."""

import json
import warnings

import gymnasium as gym
import h5py
import numpy as np
import pytest

from sb3_extract.offline import LazyFrames, Trajectory, TrajectoryDataset, load_dataset, load_hdf5, load_minari, validate

# ---------------------------------------------------------------------------------------------------------------
# fixtures
# ---------------------------------------------------------------------------------------------------------------


def _make_minari(root, dataset_id="test/tiny-v0", n_episodes=3, with_env=False):
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    rng = np.random.default_rng(0)
    obs_space = gym.spaces.Dict(
        {
            "observation": gym.spaces.Box(-10, 10, (4,), np.float32),
            "achieved_goal": gym.spaces.Box(-10, 10, (2,), np.float32),
        }
    )
    act_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    buffers, raw = [], []
    for i in range(n_episodes):
        T = 5 + i
        obs = {
            "observation": rng.normal(size=(T + 1, 4)).astype(np.float32),
            "achieved_goal": np.zeros((T + 1, 2), np.float32),
        }
        actions = rng.uniform(-1, 1, size=(T, 2)).astype(np.float32)
        sim_state = rng.normal(size=(T + 1, 3))
        buffers.append(
            EpisodeBuffer(
                id=i,
                observations=obs,
                actions=actions,
                rewards=np.arange(T, dtype=np.float64),
                terminations=np.zeros(T, bool),
                truncations=np.r_[np.zeros(T - 1, bool), [True]],
                infos={"sim_state": sim_state},
            )
        )
        raw.append((obs["observation"], actions, sim_state))
    kwargs = {"env": gym.make("Pendulum-v1")} if with_env else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            observation_space=obs_space,
            action_space=act_space,
            description="tiny",
            author="tests",
            author_email="t@example.com",
            code_permalink="none",
            algorithm_name="random",
            **kwargs,
        )
    return root / dataset_id, raw


def _make_libero(path, n_demos=3, T=6, hw=8, language="put the bowl on the plate", skip=None):
    rng = np.random.default_rng(1)
    demos = []
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["problem_info"] = json.dumps({"language_instruction": language, "domain_name": "kitchen"})
        for i in [0, 10, 2][:n_demos]:  # numeric, not lexicographic, demo order
            g = data.create_group(f"demo_{i}")
            actions = rng.normal(size=(T, 7)).astype(np.float32)
            joints = rng.normal(size=(T, 7)).astype(np.float32)
            gripper = rng.normal(size=(T, 2)).astype(np.float32)
            images = rng.integers(0, 256, size=(T, hw, hw, 3), dtype=np.uint8)
            g.create_dataset("actions", data=actions)
            g.create_dataset("states", data=rng.normal(size=(T, 11)))
            g.create_dataset("rewards", data=np.r_[np.zeros(T - 1), 1.0])
            g.create_dataset("dones", data=np.r_[np.zeros(T - 1), 1]).astype(np.uint8)
            obs = g.create_group("obs")
            obs.create_dataset("joint_states", data=joints)
            if skip != "gripper_states":
                obs.create_dataset("gripper_states", data=gripper if skip != "short" else gripper[:-1])
            obs.create_dataset("agentview_rgb", data=images)
            demos.append((i, actions, joints, gripper, images))
    return sorted(demos, key=lambda d: d[0])


# ---------------------------------------------------------------------------------------------------------------
# Minari
# ---------------------------------------------------------------------------------------------------------------


def test_load_minari_by_id_and_path(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    folder, raw = _make_minari(tmp_path, with_env=True)
    for spec in ("test/tiny-v0", folder, folder / "data"):
        ds = load_minari(spec)
        assert len(ds) == 3 and ds.obs_dim == 4 and ds.act_dim == 2
        assert ds.env_id == "Pendulum-v1"
        np.testing.assert_allclose(ds.action_low, [-1, -1])
        for traj, (obs, actions, sim_state) in zip(ds, raw, strict=True):
            assert len(traj) == len(actions)
            np.testing.assert_allclose(traj.observations, obs[:-1])  # last observation dropped
            np.testing.assert_allclose(traj.actions, actions)
            np.testing.assert_allclose(traj.states, sim_state[:-1], rtol=1e-6)
            assert traj.truncations[-1] and not traj.terminations.any()
    assert load_dataset("test/tiny-v0").total_steps == 5 + 6 + 7
    assert len(load_minari("test/tiny-v0", max_episodes=2)) == 2


def test_load_minari_errors(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="not available locally"):
        load_minari("D4RL/kitchen/mixed-v2")
    not_minari = tmp_path / "some_folder"
    not_minari.mkdir()
    with pytest.raises(ValueError, match="not a Minari dataset"):
        load_minari(not_minari)
    _make_minari(tmp_path)
    with pytest.raises(ValueError, match="observation_key"):
        load_minari("test/tiny-v0", observation_key="pixels")


# ---------------------------------------------------------------------------------------------------------------
# HDF5 (robomimic / LIBERO layout)
# ---------------------------------------------------------------------------------------------------------------


def test_load_hdf5_libero_layout(tmp_path):
    path = tmp_path / "task_demo.hdf5"
    demos = _make_libero(path)
    with load_hdf5(path) as ds:
        assert [t.name for t in ds] == ["demo_0", "demo_2", "demo_10"]
        assert ds.extra["obs_keys"] == ["gripper_states", "joint_states"]  # sorted 1-D float keys, image excluded
        for traj, (_, actions, joints, gripper, images) in zip(ds, demos, strict=True):
            assert traj.language == "put the bowl on the plate"
            np.testing.assert_allclose(traj.actions, actions)
            np.testing.assert_allclose(traj.observations, np.concatenate([gripper, joints], axis=1))
            assert isinstance(traj.images, LazyFrames) and traj.images.shape == images.shape
            np.testing.assert_array_equal(traj.images[:], images[:, ::-1])  # flipped vertically
            np.testing.assert_array_equal(traj.images[2:4], images[2:4, ::-1])
            np.testing.assert_array_equal(traj.images[[3, 1]], images[[3, 1], ::-1])
            np.testing.assert_array_equal(np.asarray(traj.images), images[:, ::-1])
            assert traj.states.shape == (6, 11) and traj.terminations[-1]
        validate(ds, min_length=6)
    unflipped = load_hdf5(path, flip_images=False, obs_keys=["joint_states"])
    np.testing.assert_array_equal(unflipped[0].images[:], demos[0][4])
    assert unflipped.obs_dim == 7
    unflipped.close()
    assert load_hdf5(path, image_key=None)[0].images is None


def test_load_hdf5_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_hdf5(tmp_path / "missing.hdf5")
    path = tmp_path / "short.hdf5"
    _make_libero(path, skip="short")
    with pytest.raises(ValueError, match=r"demo_0.*gripper_states.*5 steps"):
        load_hdf5(path)
    path = tmp_path / "missing_key.hdf5"
    _make_libero(path, skip="gripper_states")
    with pytest.raises(ValueError, match=r"demo_0.*lacks obs key 'gripper_states'"):
        load_hdf5(path, obs_keys=["joint_states", "gripper_states"])
    with pytest.raises(ValueError, match=r"demo_0.*lacks image key 'eye_in_hand_rgb'"):
        load_hdf5(path, image_key="eye_in_hand_rgb")
    with h5py.File(tmp_path / "flat.hdf5", "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(ValueError, match="no 'data' group"):
        load_hdf5(tmp_path / "flat.hdf5")


# ---------------------------------------------------------------------------------------------------------------
# npz
# ---------------------------------------------------------------------------------------------------------------


def _tiny_dataset(n=3, T=8, images=True, seed=0):
    rng = np.random.default_rng(seed)
    trajs = [
        Trajectory(
            observations=rng.normal(size=(T + i, 5)),
            actions=rng.normal(size=(T + i, 2)),
            rewards=rng.normal(size=T + i),
            terminations=np.zeros(T + i, bool),
            images=rng.integers(0, 256, size=(T + i, 4, 4, 3), dtype=np.uint8) if images else None,
            language="open the microwave" if i == 0 else None,
            name=f"t{i}",
        )
        for i in range(n)
    ]
    return TrajectoryDataset(trajs, env_id="Toy-v0", action_low=-np.ones(2), action_high=np.ones(2), source="mem")


def test_npz_round_trip(tmp_path):
    ds = _tiny_dataset()
    path = ds.to_npz(tmp_path / "d.npz")
    assert not list(tmp_path.glob("*.tmp"))
    back = load_dataset(path)
    assert len(back) == 3 and back.env_id == "Toy-v0"
    np.testing.assert_allclose(back.action_high, [1, 1])
    for a, b in zip(ds, back, strict=True):
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.images, b.images)
        np.testing.assert_array_equal(a.rewards, b.rewards)
        assert a.language == b.language and a.name == b.name and b.states is None
    assert isinstance(back[1:], TrajectoryDataset) and len(back[1:]) == 2


def test_flat_npz(tmp_path):
    obs, actions = np.arange(20, dtype=np.float32).reshape(10, 2), np.ones((10, 1), np.float32)
    timeouts = np.zeros(10, bool)
    timeouts[3] = True
    np.savez(tmp_path / "flat.npz", observations=obs, actions=actions, timeouts=timeouts)
    ds = load_dataset(tmp_path / "flat.npz")
    assert ds.lengths.tolist() == [4, 6]
    np.testing.assert_array_equal(ds[1].observations, obs[4:])
    np.savez(tmp_path / "bad.npz", foo=np.zeros(3))
    with pytest.raises(ValueError, match="neither"):
        load_dataset(tmp_path / "bad.npz")
    (tmp_path / "x.csv").write_text("1,2")
    with pytest.raises(ValueError, match="Unknown dataset file type"):
        load_dataset(tmp_path / "x.csv")


# ---------------------------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------------------------


def test_trajectory_alignment_error():
    with pytest.raises(ValueError, match="observations has 4 steps but actions has 3"):
        Trajectory(np.zeros((4, 2)), np.zeros((3, 1)))


def test_validate_bad_input(caplog):
    with pytest.raises(ValueError, match="empty"):
        validate(TrajectoryDataset([]))
    ds = _tiny_dataset(n=4)
    ds[1].actions[2, 0] = np.inf
    ds[2].observations[0, 1] = np.nan
    with pytest.raises(ValueError, match=r"trajectory 1 \('t1'\) actions contains NaN/inf \(first at step 2\)"):
        validate(ds)
    with caplog.at_level("WARNING"):
        kept = validate(ds, on_bad="skip")
    assert [t.name for t in kept] == ["t0", "t3"]
    assert "Skipping trajectory 1" in caplog.text and "Skipping trajectory 2" in caplog.text
    with pytest.raises(ValueError, match="fewer than min_length=10"):
        validate(_tiny_dataset(), min_length=10)
    assert len(validate(_tiny_dataset(), min_length=10, on_bad="skip")) == 1  # lengths 8, 9, 10
    wrong_dtype = _tiny_dataset()
    wrong_dtype[0].images = wrong_dtype[0].images.astype(np.float32)
    with pytest.raises(ValueError, match="dtype float32, expected uint8"):
        validate(wrong_dtype)
    wrong_shape = _tiny_dataset()
    wrong_shape[1].images = np.zeros((9, 4, 4, 4), np.uint8)
    with pytest.raises(ValueError, match=r"shape \(9, 4, 4, 4\), expected \(T, H, W, 3\)"):
        validate(wrong_shape)
    mixed = _tiny_dataset()
    mixed[2].images = np.zeros((10, 6, 6, 3), np.uint8)
    with pytest.raises(ValueError, match="images of shape"):
        validate(mixed)
    with pytest.raises(ValueError, match="on_bad"):
        validate(_tiny_dataset(), on_bad="ignore")
