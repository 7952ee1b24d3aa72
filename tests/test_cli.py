import json
import logging
import sys
import types

import numpy as np
import pytest
import yaml
from _offline_data import TINY, make_dataset

from sb3_extract.cli import main
from sb3_extract.commands import COMMAND_MODULES, load_commands
from sb3_extract.library import SkillLibrary
from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset
from sb3_extract.offline.extraction_io import load_extraction
from sb3_extract.testing import PointGoalEnv
from sb3_extract.wrapper import SkillEnvWrapper

EXTRACT_FLAGS = ["--embedder", "action", "--n-skills", "2", "--smoothing-window", "3", "--n-init", "1", "--no-progress-bar"]


@pytest.fixture
def data_file(tmp_path):
    return make_dataset(n_traj=5, length=20).to_npz(tmp_path / "demos.npz")


def _extract(tmp_path, data_file, out="skills", *extra):
    return main(
        [
            "extract",
            "--dataset",
            str(data_file),
            "--out",
            str(tmp_path / out),
            "--cache-dir",
            str(tmp_path / "cache"),
            *EXTRACT_FLAGS,
            *extra,
        ]
    )


def _pretrain_yaml(tmp_path, **overrides):
    path = tmp_path / "pretrain.yaml"
    path.write_text(yaml.safe_dump({**TINY, "epochs": 2, **overrides}))
    return path


def test_extract_then_pretrain_then_inspect(tmp_path, data_file, capsys, caplog):
    assert _extract(tmp_path, data_file) == 0
    skills = tmp_path / "skills"
    for name in ("segments.csv", "labels.npz", "clustering.npz", "stats.json", "extraction.json"):
        assert (skills / name).is_file(), name
    extraction, meta = load_extraction(skills)
    assert meta["embedder"]["name"] == "action" and meta["kept_trajectories"] == list(range(5))
    assert len(extraction.segments) == json.loads((skills / "stats.json").read_text())["n_segments"] > 0
    assert sum(len(lab) for lab in extraction.labels) == 100

    # a second run on the same inputs reads the embedding cache instead of embedding again
    caplog.set_level(logging.INFO)
    assert _extract(tmp_path, data_file, "skills2") == 0
    assert any("loaded from cache" in r.getMessage() for r in caplog.records)
    assert (tmp_path / "skills2" / "segments.csv").read_text() == (skills / "segments.csv").read_text()

    config = _pretrain_yaml(tmp_path)
    assert main(["pretrain", "--extraction", str(skills), "--out", str(tmp_path / "run"), "--config", str(config)]) == 0
    library_path = tmp_path / "run" / "library"
    library = SkillLibrary.load(library_path)
    assert library.n_skills == 2 and library.config.hidden_dim == TINY["hidden_dim"]
    assert library.stats["pretrain"]["epochs"] == 2 and library.embedder["name"] == "action"
    env = SkillEnvWrapper(PointGoalEnv(), str(library_path))
    env.reset(seed=1)
    _, _, _, _, info = env.step({"skill": 0, "arg": np.zeros(library.z_dim, dtype=np.float32)})
    assert info["skill_steps"] >= 1

    # a flag beats the YAML file; a finished run continues with --resume and more epochs
    assert main(["pretrain", "--extraction", str(skills), "--out", str(tmp_path / "run"), "--config", str(config)]) == 2
    assert "resume" in capsys.readouterr().err
    assert (
        main(
            [
                "pretrain",
                "--extraction",
                str(skills),
                "--out",
                str(tmp_path / "run"),
                "--config",
                str(config),
                "--epochs",
                "3",
                "--resume",
            ]
        )
        == 0
    )
    assert SkillLibrary.load(library_path).stats["pretrain"]["epochs"] == 3

    capsys.readouterr()
    assert main(["inspect", str(library_path)]) == 0
    text = capsys.readouterr().out
    assert "skills K=2" in text and "pretrain: 3 epochs" in text
    assert "decoder: open_loop, autoregressive=True, trained free_running; arguments squashed to +-2.0" in text
    assert main(["inspect", str(library_path), "--json"]) == 0
    meta = json.loads(capsys.readouterr().out)
    assert meta["model_config"]["n_skills"] == 2 and meta["has_clustering"] is True


def test_existing_output_is_kept_and_overwrite_replaces_it(tmp_path, data_file, capsys):
    assert _extract(tmp_path, data_file) == 0
    before = (tmp_path / "skills" / "segments.csv").read_text()
    assert _extract(tmp_path, data_file, "skills", "--n-skills", "3") == 2
    assert "already exists" in capsys.readouterr().err
    assert (tmp_path / "skills" / "segments.csv").read_text() == before
    assert _extract(tmp_path, data_file, "skills", "--n-skills", "3", "--overwrite") == 0
    assert json.loads((tmp_path / "skills" / "extraction.json").read_text())["cluster_config"]["n_skills"] == 3
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".skills")]  # no temporary folders left


def test_bad_input_gives_clear_errors(tmp_path, data_file, capsys):
    dataset = make_dataset(n_traj=3, length=12)
    bad = [Trajectory(t.observations, t.actions.copy(), name=t.name) for t in dataset]
    bad[2].actions[4, 1] = np.inf
    nan_file = TrajectoryDataset(bad, source="nan").to_npz(tmp_path / "nan.npz")
    assert main(["extract", "--dataset", str(nan_file), "--out", str(tmp_path / "nan_out"), *EXTRACT_FLAGS]) == 2
    assert "NaN/inf" in capsys.readouterr().err and not (tmp_path / "nan_out").exists()
    # --on-bad skip drops the bad trajectory, records which were kept, and pretraining follows that record
    assert (
        main(
            [
                "extract",
                "--dataset",
                str(nan_file),
                "--out",
                str(tmp_path / "skip_out"),
                "--on-bad",
                "skip",
                "--cache-dir",
                "none",
                *EXTRACT_FLAGS,
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "skip_out" / "extraction.json").read_text())["kept_trajectories"] == [0, 1]
    assert (
        main(
            [
                "pretrain",
                "--extraction",
                str(tmp_path / "skip_out"),
                "--out",
                str(tmp_path / "skip_run"),
                "--config",
                str(_pretrain_yaml(tmp_path, epochs=1)),
            ]
        )
        == 0
    )

    short = make_dataset(n_traj=2, length=12)
    short.trajectories[1] = Trajectory(short[1].observations[:2], short[1].actions[:2], name="tiny")
    short_file = short.to_npz(tmp_path / "short.npz")
    assert main(["extract", "--dataset", str(short_file), "--out", str(tmp_path / "short_out"), *EXTRACT_FLAGS]) == 2
    assert "fewer than min_length=3" in capsys.readouterr().err

    empty = TrajectoryDataset([], source="empty").to_npz(tmp_path / "empty.npz")
    assert main(["extract", "--dataset", str(empty), "--out", str(tmp_path / "empty_out"), *EXTRACT_FLAGS]) == 2
    assert "empty" in capsys.readouterr().err

    assert main(["extract", "--dataset", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "o"), *EXTRACT_FLAGS]) == 2
    assert "missing.npz" in capsys.readouterr().err

    config = tmp_path / "typo.yaml"
    config.write_text("n_skill: 3\n")
    assert main(["extract", "--dataset", str(data_file), "--out", str(tmp_path / "o"), "--config", str(config)]) == 2
    assert "Unknown config keys ['n_skill']" in capsys.readouterr().err
    assert main(["pretrain", "--out", str(tmp_path / "o")]) == 2
    assert "--extraction" in capsys.readouterr().err
    assert main(["pretrain", "--extraction", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")]) == 2
    assert "sb3-extract extract" in capsys.readouterr().err
    # the extraction's dataset must be the one it was made from
    assert _extract(tmp_path, data_file) == 0
    other = make_dataset(n_traj=5, length=15, seed=3).to_npz(tmp_path / "other.npz")
    assert (
        main(["pretrain", "--extraction", str(tmp_path / "skills"), "--dataset", str(other), "--out", str(tmp_path / "o")])
        == 2
    )
    assert "does not match the extraction" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_default_dataset(tmp_path, monkeypatch, capsys, data_file):
    monkeypatch.setitem(sys.modules, "sb3_extract.envs.kitchen_data", None)  # not importable
    assert main(["extract", "--out", str(tmp_path / "a"), *EXTRACT_FLAGS]) == 2
    assert "--dataset" in capsys.readouterr().err

    fake = types.ModuleType("sb3_extract.envs.kitchen_data")
    fake.default_dataset_path = lambda: tmp_path / "not_generated.npz"
    monkeypatch.setitem(sys.modules, "sb3_extract.envs.kitchen_data", fake)
    assert main(["extract", "--out", str(tmp_path / "a"), *EXTRACT_FLAGS]) == 2
    err = capsys.readouterr().err
    assert "--dataset" in err and "not been generated" in err

    fake.default_dataset_path = lambda: data_file
    assert main(["extract", "--out", str(tmp_path / "a"), "--cache-dir", "none", *EXTRACT_FLAGS]) == 0
    assert json.loads((tmp_path / "a" / "extraction.json").read_text())["dataset"]["spec"] == str(data_file.resolve())


def test_registry_is_extensible(tmp_path, monkeypatch, capsys):
    module = types.ModuleType("fake_demo_command")
    module.NAME, module.HELP = "demo", "run the demo"
    module.add_arguments = lambda parser: parser.add_argument("--steps", type=int, default=1)
    module.run = lambda args: print(f"demo {args.steps}") or 0
    monkeypatch.setitem(sys.modules, "fake_demo_command", module)
    monkeypatch.setattr("sb3_extract.commands.COMMAND_MODULES", [*COMMAND_MODULES, "fake_demo_command", "no_such_module"])
    commands, errors = load_commands()
    assert {"extract", "pretrain", "finetune", "inspect", "demo"} <= set(commands) and "no_such_module" in errors
    assert main(["demo", "--steps", "3"]) == 0
    assert capsys.readouterr().out.strip() == "demo 3"
    assert main(["no_such_module"]) == 2
    assert "unavailable" in capsys.readouterr().err


def test_language_conditioned_pretrain(tmp_path, capsys):
    data_file = make_dataset(n_traj=4, length=16, language=True).to_npz(tmp_path / "lang.npz")
    assert _extract(tmp_path, data_file) == 0
    out = ["--extraction", str(tmp_path / "skills"), "--config", str(_pretrain_yaml(tmp_path, epochs=1))]
    vectors = np.random.default_rng(0).normal(size=(4, 6)).astype(np.float32)
    np.save(tmp_path / "lang.npy", vectors)
    assert main(["pretrain", *out, "--out", str(tmp_path / "a"), "--language-embeddings", str(tmp_path / "lang.npy")]) == 0
    assert SkillLibrary.load(tmp_path / "a" / "library").obs_spec["keys"]["language"] == {"type": "vector", "shape": [6]}
    # the bundled all-MiniLM-L6-v2 (384-d) embeds each trajectory's instruction, offline
    assert main(["pretrain", *out, "--out", str(tmp_path / "b"), "--language-model", "default", "--language-cond"]) == 0
    library = SkillLibrary.load(tmp_path / "b" / "library")
    assert library.obs_spec["keys"]["language"]["shape"] == [384] and library.config.cond_dim == 384
    both = ["--language-embeddings", str(tmp_path / "lang.npy"), "--language-model", "default"]
    assert main(["pretrain", *out, "--out", str(tmp_path / "c"), *both]) == 2
    assert "not both" in capsys.readouterr().err


def test_architecture_options_flat_or_nested_in_yaml_and_as_flags(tmp_path, data_file):
    assert _extract(tmp_path, data_file) == 0
    train = {k: v for k, v in TINY.items() if k in ("batch_size", "progress_bar", "tensorboard")}
    model = {k: v for k, v in TINY.items() if k not in train}
    nested = tmp_path / "nested.yaml"
    nested.write_text(yaml.safe_dump({**train, "epochs": 1, "model": {**model, "hidden_dim": 12}}))
    common = ["pretrain", "--extraction", str(tmp_path / "skills"), "--config", str(nested)]
    assert main([*common, "--out", str(tmp_path / "a")]) == 0
    assert SkillLibrary.load(tmp_path / "a" / "library").config.hidden_dim == 12
    assert main([*common, "--out", str(tmp_path / "b"), "--hidden-dim", "10"]) == 0  # a flag beats the file
    assert SkillLibrary.load(tmp_path / "b" / "library").config.hidden_dim == 10
    both = tmp_path / "both.yaml"
    both.write_text(yaml.safe_dump({"hidden_dim": 8, "model": {"hidden_dim": 12}}))
    out = str(tmp_path / "c")
    assert main(["pretrain", "--extraction", str(tmp_path / "skills"), "--out", out, "--config", str(both)]) == 2
