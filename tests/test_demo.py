"""The main job end to end on a tiny budget: stages run, are cached, and a finished library is kept."""

import json

import pytest

pytest.importorskip("gymnasium_robotics")

from sb3_extract.cli import main  # noqa: E402
from sb3_extract.library import SkillLibrary  # noqa: E402

TINY = ["--episodes", "2", "--workers", "1", "--pretrain-steps", "3", "--rl-env-steps", "300", "--learning-starts", "100",
        "--eval-episodes", "1", "--n-skills", "3"]


def test_demo_runs_all_stages_and_reuses_them(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *TINY]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dataset"]["episodes"] == 2
    assert set(summary["skills"]) == {"0", "1", "2"}
    assert summary["env_steps"] >= 300
    for key in ("return_before", "return_after"):
        assert 0.0 <= summary[key]["mean"] <= 4.0
    library = SkillLibrary.load(out / "library")
    assert library.n_skills == 3 and library.env_id is not None
    assert (out / "rl" / "prior_sac.zip").exists()
    captured = capsys.readouterr().out
    assert "return of the untrained prior policy" in captured

    # a second run reuses every stage and leaves the finished library untouched
    weights = (out / "library" / "model.safetensors").read_bytes()
    assert main(["demo", "--out", str(out), *TINY]) == 0
    captured = capsys.readouterr().out
    assert "reusing dataset" in captured and "reusing library" in captured and "reusing trained model" in captured
    assert (out / "library" / "model.safetensors").read_bytes() == weights


def test_demo_rejects_unknown_config_keys(tmp_path, capsys):
    config = tmp_path / "demo.yaml"
    config.write_text("episodess: 3\n")
    assert main(["demo", "--out", str(tmp_path / "demo"), "--config", str(config)]) == 2
    assert "Unknown demo config keys ['episodess']" in capsys.readouterr().err
    assert not (tmp_path / "demo" / "data").exists()  # nothing was started
