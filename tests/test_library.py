import json
import pickle

import numpy as np
import pytest
import torch as th

from sb3_extract import SkillLibrary
from sb3_extract.library import CLUSTERING_FILE, FORMAT_VERSION, METADATA_FILE, WEIGHTS_FILE
from sb3_extract.testing import PointGoalEnv, make_tiny_library


@pytest.fixture
def library():
    env = PointGoalEnv()
    lib = make_tiny_library(env.observation_space, env.action_space, n_skills=3, z_dim=2, max_len=6)
    lib.clustering = {"centres": np.arange(12, dtype=np.float32).reshape(3, 4), "n_init": np.array(3)}
    lib.stats = {"segments_per_skill": [4, 5, 6]}
    return lib


def test_round_trip_is_equal(library, tmp_path):
    path = library.save(tmp_path / "lib")
    loaded = SkillLibrary.load(path)
    assert loaded.metadata() == library.metadata()
    for key, value in library.model.state_dict().items():
        assert th.equal(value, loaded.model.state_dict()[key]), key
    np.testing.assert_array_equal(loaded.clustering["centres"], library.clustering["centres"])
    z = np.array([[0.3, -1.0]], dtype=np.float32)
    a1, p1 = library.decode(1, z)
    a2, p2 = loaded.decode(1, z)
    np.testing.assert_allclose(a1, a2)
    np.testing.assert_allclose(p1, p2)
    assert a1.shape == (1, 6, 2) and p1.shape == (1, 6)
    assert loaded.path == str(path)
    # the weights are frozen: a library is an artifact, not a trainable module
    assert not any(p.requires_grad for p in loaded.model.parameters())


def test_save_overwrites_atomically(library, tmp_path):
    path = tmp_path / "lib"
    library.save(path)
    library.progress_threshold = 0.5
    library.save(path)
    assert SkillLibrary.load(path).progress_threshold == 0.5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib"]  # no temporary folders left behind


def test_missing_library_names_how_to_make_one(tmp_path):
    with pytest.raises(FileNotFoundError, match="sb3-extract"):
        SkillLibrary.load(tmp_path / "nope")


def test_truncated_weights_rejected(library, tmp_path):
    path = library.save(tmp_path / "lib")
    data = (path / WEIGHTS_FILE).read_bytes()
    (path / WEIGHTS_FILE).write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        SkillLibrary.load(path)


def test_corrupt_metadata_rejected(library, tmp_path):
    path = library.save(tmp_path / "lib")
    (path / METADATA_FILE).write_text("{not json")
    with pytest.raises(ValueError, match="Corrupt"):
        SkillLibrary.load(path)


def test_newer_format_rejected(library, tmp_path):
    path = library.save(tmp_path / "lib")
    meta = json.loads((path / METADATA_FILE).read_text())
    meta["format_version"] = FORMAT_VERSION + 1
    (path / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="format version"):
        SkillLibrary.load(path)


def test_shape_mismatch_rejected(library, tmp_path):
    path = library.save(tmp_path / "lib")
    meta = json.loads((path / METADATA_FILE).read_text())
    meta["model_config"]["z_dim"] = 3  # weights were made for z_dim=2
    (path / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="disagree with the metadata"):
        SkillLibrary.load(path)


def test_unknown_config_key_rejected(library, tmp_path):
    path = library.save(tmp_path / "lib")
    meta = json.loads((path / METADATA_FILE).read_text())
    meta["model_config"]["z_dims"] = 3
    (path / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="Unknown SkillModelConfig keys"):
        SkillLibrary.load(path)


def test_pickle_in_clustering_rejected(library, tmp_path):
    path = library.save(tmp_path / "lib")
    # an npz holding a pickled object array must not be unpickled on load
    with open(path / CLUSTERING_FILE, "wb") as handle:
        np.savez(handle, centres=np.array([{"evil": 1}], dtype=object))
    meta = json.loads((path / METADATA_FILE).read_text())
    import hashlib

    meta["files"][CLUSTERING_FILE] = hashlib.sha256((path / CLUSTERING_FILE).read_bytes()).hexdigest()
    (path / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="clustering"):
        SkillLibrary.load(path)


def test_pickled_weights_rejected(library, tmp_path):
    path = library.save(tmp_path / "lib")
    (path / WEIGHTS_FILE).write_bytes(pickle.dumps(library.model.state_dict()))
    meta = json.loads((path / METADATA_FILE).read_text())
    import hashlib

    meta["files"][WEIGHTS_FILE] = hashlib.sha256((path / WEIGHTS_FILE).read_bytes()).hexdigest()
    (path / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="Cannot read weights"):
        SkillLibrary.load(path)


def test_skill_length_uses_progress_threshold(library):
    # default threshold 1.0 (the authors'): the first step whose predicted progress reaches 1
    assert library.progress_threshold == 1.0
    assert library.skill_length(np.array([0.1, 0.5, 0.95, 0.99, 1.0, 1.0])) == 5
    assert library.skill_length(np.array([0.1, 0.5, 0.95, 0.99, 1.0, 1.0]), threshold=0.9) == 3
    assert library.skill_length(np.zeros(6)) == 6


def test_saved_files_get_normal_permissions(library, tmp_path):
    # temporary files and folders are private until renamed; the final artifact must not stay private
    import os
    import stat

    mask = os.umask(0)
    os.umask(mask)
    path = library.save(tmp_path / "lib")
    assert stat.S_IMODE(path.stat().st_mode) == 0o777 & ~mask
    assert stat.S_IMODE((path / WEIGHTS_FILE).stat().st_mode) == 0o666 & ~mask


def test_library_written_before_the_new_options_loads_as_it_was_trained(library, tmp_path):
    # a 0.1 library.json has no decoder / decoder_training / arg_bound: it was open loop, teacher forced, unsquashed
    path = library.save(tmp_path / "lib")
    meta = json.loads((path / METADATA_FILE).read_text())
    for key in ("decoder", "decoder_training", "arg_bound"):
        del meta["model_config"][key]
    (path / METADATA_FILE).write_text(json.dumps(meta))
    old = SkillLibrary.load(path)
    assert old.config.decoder == "open_loop" and old.config.decoder_training == "teacher_forcing"
    assert old.config.arg_bound is None and not old.closed_loop
    z = np.array([[0.3, -1.0]], dtype=np.float32)
    np.testing.assert_allclose(old.decode(1, z)[0], library.decode(1, z)[0])


def test_closed_loop_library_round_trip(tmp_path):
    env = PointGoalEnv()
    lib = make_tiny_library(env.observation_space, env.action_space, n_skills=3, z_dim=2, max_len=6, decoder="closed_loop")
    loaded = SkillLibrary.load(lib.save(tmp_path / "lib"))
    assert loaded.closed_loop and json.loads((tmp_path / "lib" / METADATA_FILE).read_text())["model_config"]["decoder"] == (
        "closed_loop"
    )
    obs = np.random.default_rng(0).normal(size=(2, 4)).astype(np.float32)
    states = [lib.begin([0, 2], np.zeros((2, 2))), loaded.begin([0, 2], np.zeros((2, 2)))]
    for _ in range(3):
        (a1, p1), (a2, p2) = (x.advance(s, obs) for x, s in zip((lib, loaded), states, strict=True))
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(p1, p2)
    with pytest.raises(ValueError, match="closed-loop"):
        loaded.decode(0, np.zeros(2))
