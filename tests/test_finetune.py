import numpy as np
import pytest
import torch as th
from _offline_data import TINY_TRAINING, extract, make_dataset, tiny_config

from sb3_extract.cli import main
from sb3_extract.library import SkillLibrary
from sb3_extract.offline.cluster import SkillClusterer, segment
from sb3_extract.offline.embed import embed_dataset, make_embedder
from sb3_extract.offline.extraction_io import read_segments_csv
from sb3_extract.offline.finetune import FinetuneConfig, finetune_library, label_with_library
from sb3_extract.offline.pretrain import pretrain_library
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import SkillEnvWrapper

FT = TINY_TRAINING


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    root = tmp_path_factory.mktemp("base")
    dataset = make_dataset(n_traj=5, length=20)
    pretrain_library(
        dataset, extract(dataset), tiny_config(epochs=1), root / "run", embedder={"name": "action", "kwargs": {}}
    )
    return root / "run" / "library"


def test_finetune_labels_with_saved_clustering_and_writes_new_library(base, tmp_path):
    before = (base / "model.safetensors").read_bytes()
    source = SkillLibrary.load(base)
    target = make_dataset(n_traj=3, length=16, seed=7)
    tuned = finetune_library(base, target, FinetuneConfig(epochs=2, val_fraction=0.0, **FT), tmp_path / "ft")

    # labels come from the saved clustering model, not from a refit
    clusterer = SkillClusterer.from_arrays(source.clustering)
    expected = segment(clusterer.predict(embed_dataset(target, make_embedder("action"), progress=False)), clusterer.config)
    assert read_segments_csv(tmp_path / "ft" / "segments.csv") == expected
    assert tuned.stats["finetune"]["n_segments"] == len(expected)
    assert tuned.stats["finetune"]["epochs"] == 2 and "pretrain" in tuned.stats

    loaded = SkillLibrary.load(tmp_path / "ft" / "library")
    changed = [k for k, v in source.model.state_dict().items() if not th.equal(v, loaded.model.state_dict()[k])]
    assert changed  # training continued from the base weights...
    assert (base / "model.safetensors").read_bytes() == before  # ...and the base library is untouched
    np.testing.assert_array_equal(loaded.clustering["centres"], source.clustering["centres"])
    env = SkillEnvWrapper(PointGoalEnv(), str(tmp_path / "ft" / "library"))
    env.reset(seed=0)
    assert env.step({"skill": 1, "arg": np.zeros(loaded.z_dim, dtype=np.float32)})[4]["skill_steps"] >= 1


def test_finetune_starts_from_library_weights(base, tmp_path):
    # with a learning rate too small to move them, the fine-tuned weights equal the base weights
    target = make_dataset(n_traj=2, length=16, seed=3)
    tuned = finetune_library(
        base, target, FinetuneConfig(epochs=1, lr=1e-12, weight_decay=0.0, val_fraction=0.0, **FT), tmp_path / "ft"
    )
    for key, value in SkillLibrary.load(base).model.state_dict().items():
        th.testing.assert_close(tuned.model.state_dict()[key], value, rtol=1e-6, atol=1e-6)


def test_bad_input(base, tmp_path):
    config = FinetuneConfig(epochs=1, **FT)
    with pytest.raises(ValueError, match="3-d actions but the library decodes 2-d"):
        finetune_library(base, make_dataset(n_traj=2, act_dim=3), config, tmp_path / "ft")
    assert not (tmp_path / "ft").exists()

    wider = make_dataset(n_traj=2)
    for traj in wider:
        traj.observations = np.concatenate([traj.observations, traj.observations], axis=1)
    with pytest.raises(ValueError, match=r"wants \[4\] vectors, the dataset has 8-d"):
        finetune_library(base, wider, config, tmp_path / "ft")

    from gymnasium import spaces

    plain = make_tiny_library(spaces.Box(-2, 2, (4,)), spaces.Box(-1, 1, (2,)), n_skills=2, max_len=8)
    with pytest.raises(ValueError, match="no saved clustering"):
        finetune_library(plain, make_dataset(n_traj=2), config, tmp_path / "ft")
    with pytest.raises(ValueError, match="embedder"):
        label_with_library(
            SkillLibrary(plain.model, plain.action_low, plain.action_high, clustering=SkillLibrary.load(base).clustering),
            make_dataset(n_traj=2),
        )
    assert not (tmp_path / "ft").exists()


def test_finetune_cli(base, tmp_path, capsys):
    target = make_dataset(n_traj=3, length=16, seed=5).to_npz(tmp_path / "target.npz")
    flags = ["--epochs", "1", "--batch-size", "8", "--no-progress-bar", "--no-tensorboard"]
    assert main(["finetune", "--library", str(base), "--dataset", str(target), "--out", str(tmp_path / "ft"), *flags]) == 0
    assert SkillLibrary.load(tmp_path / "ft" / "library").stats["finetune"]["epochs"] == 1
    bad = make_dataset(n_traj=2, act_dim=3).to_npz(tmp_path / "bad.npz")
    assert main(["finetune", "--library", str(base), "--dataset", str(bad), "--out", str(tmp_path / "ft2"), *flags]) == 2
    assert "3-d actions" in capsys.readouterr().err and not (tmp_path / "ft2").exists()
