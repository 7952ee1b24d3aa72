"""The README's security note, checked: a model zip's `data` can run code on PriorSAC.load (SB3 semantics);
loading only its tensors with set_parameters does not, and gives the same policy."""

import base64
import json
import os
import pickle
import zipfile

import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor

from sb3_extract.algos import PriorSAC
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import SkillEnvWrapper

th.set_num_threads(1)

FAST = dict(learning_starts=40, batch_size=16, buffer_size=500, policy_kwargs=dict(net_arch=[32, 32]))


class MakesADirectory:
    """Unpickling this calls ``os.makedirs(path)``: a harmless stand-in for arbitrary code."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return os.makedirs, (self.path,)


def test_untrusted_zip(tmp_path):
    base = PointGoalEnv(max_steps=30)
    library = make_tiny_library(base.observation_space, base.action_space).save(tmp_path / "library")
    env = SkillEnvWrapper(Monitor(PointGoalEnv(max_steps=30)), library)
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST).learn(150)
    model.save(tmp_path / "model.zip")
    obs = np.stack([env.reset(seed=i)[0] for i in range(5)])
    expected, _ = model.predict(obs, deterministic=True)

    # someone adds a serialized entry to the zip's `data`, as SB3 itself writes the objects JSON cannot hold
    marker = tmp_path / "code_ran"
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        files = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(files["data"])
    assert any(isinstance(value, dict) and ":serialized:" in value for value in data.values())  # SB3 pickles some
    payload = base64.b64encode(pickle.dumps(MakesADirectory(str(marker)))).decode()
    data["extra"] = {":type:": "<class 'object'>", ":serialized:": payload}
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "untrusted.zip", "w") as archive:
        for name, content in files.items():
            archive.writestr(name, content)

    PriorSAC.load(tmp_path / "untrusted.zip", env=env, device="cpu")
    assert marker.is_dir()  # PriorSAC.load unpickles `data`: the code ran
    marker.rmdir()

    # the README's recipe: build the model yourself, then read only the tensors (torch.load(weights_only=True))
    safe = PriorSAC("SkillPolicy", env, seed=1, **FAST)
    assert not np.array_equal(safe.predict(obs, deterministic=True)[0], expected)
    safe.set_parameters(str(tmp_path / "untrusted.zip"), device="cpu")
    assert not marker.exists()
    np.testing.assert_array_equal(safe.predict(obs, deterministic=True)[0], expected)
