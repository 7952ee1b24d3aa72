"""PriorSAC save / load: identical deterministic predictions, learning continues, no library inside the zip."""

import json
import zipfile

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.monitor import Monitor

from sb3_extract.algos import PriorSAC
from sb3_extract.library import SkillLibrary
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import SkillEnvWrapper

th.set_num_threads(1)

FAST = dict(learning_starts=40, batch_size=16, buffer_size=500, policy_kwargs=dict(net_arch=[32, 32]))


def observations(env, n=5):
    return np.stack([env.reset(seed=i)[0] for i in range(n)])


@pytest.fixture
def library_path(tmp_path):
    base = PointGoalEnv(max_steps=30)
    make_tiny_library(base.observation_space, base.action_space).save(tmp_path / "library")
    return str(tmp_path / "library")


@pytest.mark.parametrize("alpha_z", [0.01, "auto"])
def test_save_load_same_predictions(tmp_path, library_path, alpha_z):
    env = SkillEnvWrapper(Monitor(PointGoalEnv(max_steps=30)), library_path)
    model = PriorSAC("SkillPolicy", env, seed=0, alpha_z=alpha_z, skill_ratio_floor=1e-3, **FAST).learn(200)
    obs = observations(env)
    expected, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")

    # the zip holds JSON data and tensors, no pickled library: only its path
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        names = set(archive.namelist())
        data = json.loads(archive.read("data"))
    assert {"data", "policy.pth", "actor.optimizer.pth", "critic.optimizer.pth"} <= names
    assert "library" not in data and data["library_path"] == library_path
    assert not any("library" in name for name in names)

    # without an env: the library is reloaded from the stored path
    loaded = PriorSAC.load(tmp_path / "model.zip", device="cpu")
    assert isinstance(loaded.library, SkillLibrary) and loaded.library.path == library_path
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    for key, value in model.policy.state_dict().items():
        assert th.equal(value, loaded.policy.state_dict()[key]), key
    assert loaded.skill_ratio_floor == 1e-3  # settings come back from the zip
    if alpha_z == "auto":
        assert loaded.log_alpha_z is not None and th.equal(loaded.log_alpha_z, model.log_alpha_z)
    # an explicit library path works too
    loaded = PriorSAC.load(tmp_path / "model.zip", device="cpu", library=library_path)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)

    # with an env: learning continues from the saved counters
    loaded = PriorSAC.load(tmp_path / "model.zip", env=env, device="cpu")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    steps, updates = loaded.num_timesteps, loaded._n_updates
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps >= steps + 100 and loaded._n_updates > updates
    assert not np.array_equal(loaded.predict(obs, deterministic=True)[0], expected)


def test_a_model_saved_before_a_setting_existed_loads_with_the_value_it_trained_with(tmp_path, library_path):
    # a zip written before skill_ratio_floor existed (its data without the key) resumes without the floor, not
    # with today's default; a zip that stores the setting keeps it, from a path or a file object
    env = SkillEnvWrapper(Monitor(PointGoalEnv(max_steps=30)), library_path)
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST)
    assert model.skill_ratio_floor == 1e-4
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as archive, zipfile.ZipFile(tmp_path / "old.zip", "w") as old:
        for name in archive.namelist():
            content = archive.read(name)
            if name == "data":
                data = json.loads(content)
                del data["skill_ratio_floor"]
                content = json.dumps(data).encode()
            old.writestr(name, content)
    assert PriorSAC.load(tmp_path / "old.zip", device="cpu").skill_ratio_floor is None
    assert PriorSAC.load(str(tmp_path / "old"), device="cpu").skill_ratio_floor is None  # SB3 appends .zip
    assert PriorSAC.load(tmp_path / "old.zip", device="cpu", skill_ratio_floor=1e-3).skill_ratio_floor == 1e-3
    assert PriorSAC.load(tmp_path / "model.zip", device="cpu").skill_ratio_floor == 1e-4
    with open(tmp_path / "old.zip", "rb") as handle:
        assert PriorSAC.load(handle, device="cpu").skill_ratio_floor is None


def test_in_memory_library_needs_library_on_load(tmp_path):
    env = SkillEnvWrapper(
        Monitor(PointGoalEnv(max_steps=30)), make_tiny_library(PointGoalEnv().observation_space, PointGoalEnv().action_space)
    )
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST).learn(100)
    expected, _ = model.predict(observations(env), deterministic=True)
    with pytest.warns(UserWarning, match="never saved"):
        model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="no skill library"):
        PriorSAC.load(tmp_path / "model.zip", device="cpu")
    loaded = PriorSAC.load(tmp_path / "model.zip", device="cpu", library=env.library)
    np.testing.assert_array_equal(loaded.predict(observations(env), deterministic=True)[0], expected)
    loaded = PriorSAC.load(tmp_path / "model.zip", env=env, device="cpu")
    np.testing.assert_array_equal(loaded.predict(observations(env), deterministic=True)[0], expected)


def test_load_checks_the_env(tmp_path, library_path):
    env = SkillEnvWrapper(Monitor(PointGoalEnv(max_steps=30)), library_path, gamma=0.95)
    model = PriorSAC("SkillPolicy", env, seed=0, gamma=0.95, smdp=True, **FAST)
    model.save(tmp_path / "model.zip")
    # under semi-MDP discounting the saved gamma (0.95) is checked against the wrapper's, not the default
    PriorSAC.load(tmp_path / "model.zip", env=env, device="cpu")
    with pytest.raises(ValueError, match="gamma"):
        PriorSAC.load(tmp_path / "model.zip", env=SkillEnvWrapper(PointGoalEnv(), library_path, gamma=0.99))
    with pytest.raises(ValueError, match="SkillEnvWrapper"):
        model.set_env(Monitor(PointGoalEnv()))
