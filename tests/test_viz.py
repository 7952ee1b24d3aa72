"""Plots: each writes a non-empty PNG from tiny data; the log readers return the numbers the logs hold."""

import json

import numpy as np
import pytest
from gymnasium import spaces

pytest.importorskip("matplotlib")

from matplotlib.image import imread  # noqa: E402

from sb3_extract import viz  # noqa: E402
from sb3_extract.offline.cluster import ClusterConfig, Segment, extract_skills  # noqa: E402
from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path, min_bytes=5_000):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > min_bytes
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert image[..., :3].std() > 0.01  # not a blank canvas
    assert not list(path.parent.glob(f".{path.name}.*"))  # no temporary file left behind


def toy_dataset(n=12, size=16, seed=0, images=True, states=False) -> TrajectoryDataset:
    """A dot that moves right, then up: two skills; frames show the dot."""
    rng = np.random.default_rng(seed)
    trajectories = []
    for i in range(n):
        length = int(rng.integers(20, 30))
        switch = int(rng.integers(8, length - 8))
        actions = np.zeros((length, 2), np.float32)
        actions[:switch, 0], actions[switch:, 1] = 1.0, 1.0
        pos = np.cumsum(0.03 * actions, axis=0) + 0.1
        frames = np.zeros((length, size, size, 3), np.uint8)
        for t, (x, y) in enumerate(pos):
            frames[t, int((1 - y) * (size - 1)), int(x * (size - 1))] = 255
        trajectories.append(Trajectory(observations=pos.astype(np.float32), actions=actions,
                                       images=frames if images else None, states=pos if states else None, name=f"d{i}"))
    return TrajectoryDataset(trajectories, action_low=-np.ones(2), action_high=np.ones(2))


@pytest.fixture(scope="module")
def extraction():
    dataset = toy_dataset()
    embeddings = [t.actions + 0.01 * np.arange(len(t))[:, None] for t in dataset]
    return dataset, embeddings, extract_skills(embeddings, ClusterConfig(n_skills=2, smoothing_window=3, n_init=1))


def test_pca(extraction, tmp_path):
    _, embeddings, result = extraction
    path = viz.plot_embedding_pca(embeddings, result.labels, tmp_path / "pca.png", n_trajectories=5,
                                  centres=result.clusterer.centres)
    assert path == tmp_path / "pca.png"
    assert_png(path)
    with pytest.raises(ValueError, match="label arrays"):
        viz.plot_embedding_pca(embeddings, result.labels[:-1], tmp_path / "bad.png")
    with pytest.raises(ValueError, match="ending in .png"):
        viz.plot_embedding_pca(embeddings, result.labels, tmp_path / "pca.jpg")


def test_pca_of_motion_features_through_the_clusterer(extraction, tmp_path):
    dataset, _, _ = extraction
    positions = [t.observations for t in dataset]  # x moves, then y: each column its own group
    motion = extract_skills(positions, ClusterConfig(n_skills=2, diff="motion", smoothing_window=3, n_init=1,
                                                     motion_past=2, motion_future=6))
    # the centres live in the 2 motion shares, not in the embeddings: drawn only through the clusterer's features
    assert_png(viz.plot_embedding_pca(positions, motion.labels, tmp_path / "motion.png", diff="motion",
                                      centres=motion.clusterer.centres, features_of=motion.clusterer.features))
    with pytest.raises(ValueError, match="centres must be"):
        viz.plot_embedding_pca(positions, motion.labels, tmp_path / "raw.png", diff="none",
                               centres=np.zeros((2, 3)))


def test_skill_lengths(extraction, tmp_path):
    _, _, result = extraction
    assert_png(viz.plot_skill_lengths(result.segments, tmp_path / "lengths.png", n_skills=3))  # skill 2 has no segment
    assert_png(viz.plot_length_summary(result.stats, tmp_path / "summary.png"))
    with pytest.raises(ValueError, match="No segments"):
        viz.plot_skill_lengths([], tmp_path / "empty.png")


def test_filmstrips_from_images_and_states(extraction, tmp_path):
    dataset, _, result = extraction
    assert_png(viz.plot_filmstrips(result.segments, viz.dataset_frame_source(dataset), tmp_path / "film.png",
                                   per_skill=2, n_frames=4))
    # no stored frames: rendered from the recorded states by the given renderer, at the segment's own steps
    stateful = toy_dataset(images=False, states=True)
    rendered = []

    def render(states):
        rendered.append(len(states))
        return np.stack([np.full((8, 8, 3), int(255 * s[0]) % 256, np.uint8) for s in states])

    seg = Segment(trajectory=1, start=2, end=12, skill=0)
    assert_png(viz.plot_filmstrips([seg], viz.dataset_frame_source(stateful, render), tmp_path / "r.png", n_frames=5),
               min_bytes=1_000)
    assert rendered == [5]
    with pytest.raises(ValueError, match="neither images nor simulator states"):
        viz.plot_filmstrips([seg], viz.dataset_frame_source(toy_dataset(images=False)), tmp_path / "none.png")


def write_monitor(path, t_start, rows):
    with open(path, "w") as handle:
        handle.write("#" + json.dumps({"t_start": t_start, "env_id": "x"}) + "\n")
        handle.write("r,l,t\n")
        for r, length, t in rows:
            handle.write(f"{r},{length},{t}\n")


def test_learning_curve_readers(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    # two envs' monitor files merge by wall time; x = cumulative episode lengths (env steps)
    write_monitor(run / "0.monitor.csv", 100.0, [(1.0, 10, 1.0), (3.0, 20, 5.0)])
    write_monitor(run / "1.monitor.csv", 102.0, [(2.0, 30, 1.0)])
    curve = viz.load_learning_curve(run)
    assert curve.source == "monitor"
    np.testing.assert_allclose(curve.steps, [10, 40, 60])
    np.testing.assert_allclose(curve.returns, [1.0, 2.0, 3.0])

    np.savez(run / "evaluations.npz", timesteps=np.array([50, 100]), results=np.array([[1.0, 3.0], [4.0, 4.0]]),
             ep_lengths=np.ones((2, 2)))
    evaluation = viz.load_learning_curve(run, source="evaluations")
    np.testing.assert_allclose(evaluation.returns, [2.0, 4.0])
    np.testing.assert_allclose(evaluation.spread, [1.0, 0.0])

    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(tmp_path / "tb" / "PriorSAC_1")) as writer:
        for step, value in [(100, -1.0), (200, 0.5)]:
            writer.add_scalar("rollout/ep_rew_mean", value, step)
    board = viz.load_learning_curve(tmp_path / "tb")
    assert board.source == "tensorboard"
    np.testing.assert_allclose(board.steps, [100, 200])
    np.testing.assert_allclose(board.returns, [-1.0, 0.5])

    path = viz.plot_learning_curve({"monitor": run, "eval": evaluation, "tb": board}, tmp_path / "curve.png", window=2)
    assert_png(path)


@pytest.fixture
def empty_run_dir(tmp_path):
    (tmp_path / "empty").mkdir()
    return tmp_path / "empty"


def test_no_logs(empty_run_dir):
    with pytest.raises(FileNotFoundError, match="No Monitor CSVs"):
        viz.load_learning_curve(empty_run_dir)


def test_report_command(tmp_path, capsys):
    """`sb3-extract extract` then `sb3-extract report` on the extraction folder and a run folder."""
    from sb3_extract.cli import main

    toy_dataset().to_npz(tmp_path / "toy.npz")
    extraction = tmp_path / "extraction"
    assert main(["extract", "--dataset", str(tmp_path / "toy.npz"), "--embedder", "action", "--out", str(extraction),
                 "--n-skills", "2", "--smoothing-window", "3", "--cache-dir", "none", "--no-progress-bar"]) == 0
    run = tmp_path / "run"
    run.mkdir()
    write_monitor(run / "0.monitor.csv", 0.0, [(float(i), 25, float(i)) for i in range(6)])
    out = tmp_path / "report"
    assert main(["report", str(extraction), str(run), "--out", str(out), "--per-skill", "2"]) == 0
    for name in ("pca", "skill_lengths", "filmstrips", "learning_curve"):
        assert_png(out / f"{name}.png")
    assert f"pca: {out / 'pca.png'}" in capsys.readouterr().out
    # nothing recognisable: one clear error line, exit status 2
    assert main(["report", str(tmp_path / "report")]) == 2
    assert "Nothing to plot" in capsys.readouterr().err


def test_extract_and_report_motion_skills_from_the_command_line(tmp_path, capsys):
    from sb3_extract.cli import main

    toy_dataset().to_npz(tmp_path / "toy.npz")
    extraction = tmp_path / "extraction"
    assert main(["extract", "--dataset", str(tmp_path / "toy.npz"), "--embedder", "state", "--out", str(extraction),
                 "--n-skills", "2", "--smoothing-window", "3", "--diff", "motion", "--motion-groups", "[[0], [1]]",
                 "--motion-past", "2", "--motion-future", "6", "--cache-dir", "none", "--no-progress-bar"]) == 0
    meta = json.loads((extraction / "clustering.json").read_text())
    assert meta["config"]["diff"] == "motion" and meta["config"]["motion_groups"] == [[0], [1]]
    assert main(["report", str(extraction), "--out", str(tmp_path / "report")]) == 0
    assert_png(tmp_path / "report" / "pca.png")


def test_report_on_demo_layout(extraction, tmp_path, monkeypatch):
    """`report runs/demo` finds extract/, library/ and rl/ below it; a relative dataset path recorded by a run in
    another folder (the demo writes a plain path) is found beside the folder's parents."""
    from sb3_extract.commands.report import build_report
    from sb3_extract.offline.extraction_io import save_extraction
    from sb3_extract.testing import make_tiny_library

    dataset, _, result = extraction
    demo = tmp_path / "runs" / "demo"
    dataset.to_npz(demo / "data.npz")
    save_extraction(result, demo / "extract", {"dataset": "runs/demo/data.npz", "embedder": {"name": "action"}})
    library = make_tiny_library(spaces.Box(-1, 1, (2,)), spaces.Box(-1, 1, (2,)), n_skills=2)
    library.stats = {"extraction": result.stats}
    library.save(demo / "library")
    (demo / "rl").mkdir()
    write_monitor(demo / "rl" / "0.monitor.csv", 0.0, [(float(i), 20, float(i)) for i in range(5)])
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    written, notes = build_report([demo])
    assert sorted(written) == ["filmstrips", "learning_curve", "library_lengths", "pca", "skill_lengths"], notes
    for path in written.values():
        assert path.parent == demo / "report"
        assert_png(path)


def test_kitchen_state_renderer(tmp_path):
    """The default frame source of filmstrips re-renders recorded kitchen states (one model for every call)."""
    pytest.importorskip("mujoco")
    from sb3_extract.envs.kitchen import KitchenTaskEnv

    env = KitchenTaskEnv()
    env.reset(seed=0)
    states = []
    for _ in range(4):
        states.append(env.get_sim_state())
        for _ in range(5):
            env.step(np.ones(9))  # joint velocities: the arm moves between recorded states
    env.close()
    trajectory = Trajectory(observations=np.zeros((4, 59)), actions=np.zeros((4, 9)), states=np.array(states))
    frames = viz.dataset_frame_source(TrajectoryDataset([trajectory]))
    images = frames(0, np.array([0, 3]))
    assert images.shape == (2, 96, 96, 3) and images.dtype == np.uint8
    assert np.abs(images[0].astype(int) - images[1].astype(int)).mean() > 0.5  # the arm moved
    assert_png(viz.plot_filmstrips([Segment(0, 0, 4, 0)], frames, tmp_path / "kitchen.png", n_frames=3), min_bytes=1_000)
