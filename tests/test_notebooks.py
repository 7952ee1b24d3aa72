"""The notebooks run top to bottom (nbclient), on their own toy data and on demo-style artifacts."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def execute(name: str, workdir: Path) -> list[str]:
    """Run a notebook with ``workdir/notebooks`` as its folder (so ``../runs/demo`` means ``workdir/runs/demo``);
    return the text of its stream outputs."""
    folder = workdir / "notebooks"
    folder.mkdir(parents=True, exist_ok=True)
    notebook = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(notebook, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(folder)}})
    client.execute()  # raises CellExecutionError on the first failing cell
    texts = []
    for cell in notebook.cells:
        for output in cell.get("outputs", []):
            if output.get("output_type") == "stream":
                texts.append(output["text"])
            elif output.get("output_type") == "display_data":
                texts.append("[image]" if "image/png" in output["data"] else json.dumps(output["data"]))
    return texts


def test_quickstart_toy(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_EXTRACT_QUICKSTART_STEPS", "1500")
    monkeypatch.setenv("SB3_EXTRACT_QUICKSTART_EVAL_EPISODES", "2")
    out = "".join(execute("quickstart.ipynb", tmp_path))
    assert "using a tiny library made here" in out and "return of the prior policy" in out and "[image]" in out
    work = tmp_path / "notebooks" / "quickstart_out"
    assert (work / "pretrain" / "library" / "library.json").is_file()
    assert (work / "prior_sac.zip").is_file() and (work / "learning_curve.png").stat().st_size > 5_000


@pytest.mark.slow  # ~25 s: the kitchen env is built three times
def test_quickstart_with_demo_library(tmp_path, monkeypatch):
    """With runs/demo/library present the notebook trains on the kitchen target task instead."""
    import sb3_extract  # noqa: F401
    from sb3_extract.testing import make_tiny_library

    env = gym.make(sb3_extract.KITCHEN_TARGET_ENV_ID)
    make_tiny_library(env.observation_space, env.action_space, max_len=10).save(tmp_path / "runs" / "demo" / "library")
    env.close()
    monkeypatch.setenv("SB3_EXTRACT_QUICKSTART_STEPS", "300")
    monkeypatch.setenv("SB3_EXTRACT_QUICKSTART_EVAL_EPISODES", "1")
    out = "".join(execute("quickstart.ipynb", tmp_path))
    assert "using ../runs/demo/library" in out and "action_dim=9" in out and "[image]" in out


def test_skills_toy(tmp_path):
    out = "".join(execute("skills.ipynb", tmp_path))
    assert "using a toy dataset made here" in out and out.count("[image]") == 3
    assert "per skill [" in out and "agree with the extraction on 100%" in out
    for name in ("pca", "skill_lengths", "filmstrips"):
        assert (tmp_path / "notebooks" / "skills_out" / f"{name}.png").stat().st_size > 5_000


@pytest.mark.slow  # ~12 s more on top of the toy run
def test_skills_with_demo_extraction(tmp_path):
    """With runs/demo/extract present the notebook reads that extraction, its dataset and its embedder."""
    from sb3_extract.cli import main
    from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset

    rng = np.random.default_rng(0)
    trajectories = []
    for _ in range(8):
        actions = np.repeat(np.eye(2, dtype=np.float32), 12, axis=0) + rng.normal(0, 0.05, (24, 2)).astype(np.float32)
        frames = rng.integers(0, 255, (24, 8, 8, 3), dtype=np.uint8)
        trajectories.append(Trajectory(observations=np.cumsum(actions, axis=0), actions=actions, images=frames))
    TrajectoryDataset(trajectories).to_npz(tmp_path / "data.npz")
    assert main(["extract", "--dataset", str(tmp_path / "data.npz"), "--embedder", "action", "--n-skills", "2",
                 "--smoothing-window", "3", "--cache-dir", "none", "--no-progress-bar",
                 "--out", str(tmp_path / "runs" / "demo" / "extract")]) == 0
    out = "".join(execute("skills.ipynb", tmp_path))
    assert "using ../runs/demo/extract" in out and "n=8" in out and out.count("[image]") == 3
