"""Skill extraction: differences, K-means, median filter, segments, persistence, bad input."""

import json

import numpy as np
import pytest
from scipy.signal import medfilt

from sb3_extract.offline import (
    ClusterConfig,
    Segment,
    SkillClusterer,
    compute_differences,
    extract_skills,
    median_filter,
    segment,
)


def _skill_trajectories(n_traj=6, dim=5, seed=0, noise=0.05):
    """Trajectories whose embedding *differences* visit three well-separated points in a known order."""
    rng = np.random.default_rng(seed)
    offsets = np.array([[0.0] * dim, [5.0] + [0.0] * (dim - 1), [0.0, 5.0] + [0.0] * (dim - 2)], dtype=np.float32)
    trajs, truth = [], []
    for _ in range(n_traj):
        lengths = rng.integers(10, 16, size=3)
        phases = np.repeat(np.arange(3), lengths)
        base = rng.normal(size=dim).astype(np.float32) * 3  # per-trajectory first frame, removed by the diff
        emb = base + offsets[phases] + rng.normal(scale=noise, size=(len(phases), dim)).astype(np.float32)
        emb[0] = base  # first frame: difference exactly 0 before duplication
        trajs.append(emb.astype(np.float32))
        truth.append(phases)
    return trajs, truth


def test_differences_duplicate_first_step():
    emb = [np.array([[1.0, 1.0], [2.0, 3.0], [4.0, 1.0]], dtype=np.float32)]
    feats, dup = compute_differences(emb, "first")
    np.testing.assert_allclose(feats, [[1.0, 2.0], [1.0, 2.0], [3.0, 0.0]])
    assert dup.tolist() == [True, False, False]
    raw, dup = compute_differences(emb, "none")
    np.testing.assert_allclose(raw, emb[0])
    assert not dup.any()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_median_filter_zero_padding_matches_scipy(seed):
    labels = np.random.default_rng(seed).integers(0, 8, size=40)
    np.testing.assert_array_equal(median_filter(labels, 7, "zero"), medfilt(labels, 7).astype(np.int64))


def test_median_filter_edge_padding_keeps_ends():
    labels = np.array([5, 5, 5, 5, 2, 2, 2, 2, 2, 5, 5, 5])
    zero = median_filter(labels, 7, "zero")
    edge = median_filter(labels, 7, "edge")
    assert zero[0] != 5 or zero[-1] != 5  # zero padding biases the ends toward label 0 ...
    assert edge[0] == 5 and edge[-1] == 5  # ... edge padding does not
    # an isolated outlier inside a run is removed
    np.testing.assert_array_equal(median_filter(np.array([1] * 5 + [3] + [1] * 5), 7), [1] * 11)


def test_segment_maximal_runs_and_short_rules():
    labels = [np.array([0, 0, 0, 1, 2, 2, 2, 2]), np.array([3, 3])]
    segs = segment(labels, ClusterConfig(n_skills=4))
    assert segs == [Segment(0, 0, 3, 0), Segment(0, 3, 4, 1), Segment(0, 4, 8, 2), Segment(1, 0, 2, 3)]
    dropped = segment(labels, ClusterConfig(n_skills=4, min_segment_length=3, short_segment_rule="drop"))
    assert dropped == [Segment(0, 0, 3, 0), Segment(0, 4, 8, 2)]  # not merged into a neighbour
    kept = segment(labels, ClusterConfig(n_skills=4, min_segment_length=3, short_segment_rule="keep"))
    assert kept == segs
    with pytest.raises(ValueError, match="shorter than min_segment_length"):
        segment(labels, ClusterConfig(n_skills=4, min_segment_length=3, short_segment_rule="error"))


@pytest.mark.parametrize("minibatch", [False, True])
def test_extract_recovers_planted_skills(minibatch):
    trajs, truth = _skill_trajectories()
    result = extract_skills(trajs, ClusterConfig(n_skills=3, minibatch=minibatch, batch_size=32, seed=0))
    flat_pred, flat_true = np.concatenate(result.labels), np.concatenate(truth)
    # labels are a permutation of the truth (allow the smoothing to blur a step at each boundary)
    mapping = {t: np.bincount(flat_pred[flat_true == t]).argmax() for t in range(3)}
    assert len(set(mapping.values())) == 3
    assert np.mean(np.vectorize(mapping.get)(flat_true) == flat_pred) > 0.97
    # step 0 shares the label of step 1 (duplicated first difference), never a special "origin" cluster
    assert all(lab[0] == lab[1] for lab in result.labels)
    stats = result.stats
    assert sum(stats["segments_per_skill"]) == len(result.segments) == stats["n_segments"]
    assert stats["silhouette"] > 0.8
    assert stats["fit"]["algorithm"] == ("MiniBatchKMeans" if minibatch else "KMeans")
    assert stats["fit"]["n_frames"] == len(flat_true) - len(trajs)  # duplicated step-0 rows left out of the fit
    for k, hist in stats["length_histogram"].items():
        assert sum(hist["counts"]) == stats["segments_per_skill"][int(k)]
    json.dumps(stats)  # serialisable
    # segments tile each trajectory (min_segment_length=1)
    for i, lab in enumerate(result.labels):
        segs = [s for s in result.segments if s.trajectory == i]
        assert segs[0].start == 0 and segs[-1].end == len(lab)
        assert all(a.end == b.start for a, b in zip(segs, segs[1:], strict=False))
        assert all((lab[s.start : s.end] == s.skill).all() for s in segs)


def test_seeded_and_deterministic():
    trajs, _ = _skill_trajectories(seed=3)
    cfg = ClusterConfig(n_skills=4, seed=7, n_init=2)
    a = extract_skills(trajs, cfg)
    b = extract_skills(trajs, cfg)
    np.testing.assert_array_equal(a.clusterer.centres, b.clusterer.centres)
    assert all(np.array_equal(x, y) for x, y in zip(a.labels, b.labels, strict=True))


def test_save_load_and_predict_new_demos(tmp_path):
    trajs, _ = _skill_trajectories(seed=1)
    new, _ = _skill_trajectories(seed=9, n_traj=2)
    clusterer = SkillClusterer(ClusterConfig(n_skills=3)).fit(trajs)
    path = clusterer.save(tmp_path / "clusterer")
    assert path.suffix == ".npz" and path.with_suffix(".json").is_file()
    assert json.loads(path.with_suffix(".json").read_text())["config"]["n_skills"] == 3
    with np.load(path, allow_pickle=False) as data:  # loads without pickle
        assert data["centres"].shape == (3, 5)
    loaded = SkillClusterer.load(path)
    assert loaded.config == clusterer.config
    for x, y in zip(loaded.predict(new), clusterer.predict(new), strict=True):
        np.testing.assert_array_equal(x, y)
    again = SkillClusterer.from_arrays(clusterer.to_arrays())
    np.testing.assert_array_equal(again.centres, clusterer.centres)
    with pytest.raises(ValueError, match="dimension"):
        loaded.predict([np.zeros((10, 4), np.float32)])


def test_bad_input():
    trajs, _ = _skill_trajectories(n_traj=2)
    with pytest.raises(ValueError, match="empty"):
        extract_skills([], ClusterConfig(n_skills=2))
    with pytest.raises(ValueError, match="shorter than the smoothing window"):
        extract_skills(trajs + [np.zeros((5, 5), np.float32)], ClusterConfig(n_skills=2))
    with pytest.raises(ValueError, match="larger than the number of frames"):
        extract_skills([np.random.rand(8, 3).astype(np.float32)], ClusterConfig(n_skills=9))
    with pytest.raises(ValueError, match="distinct"):
        extract_skills([np.tile(np.arange(3, dtype=np.float32), (10, 1))], ClusterConfig(n_skills=2))
    bad = [t.copy() for t in trajs]
    bad[1][4, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        extract_skills(bad, ClusterConfig(n_skills=2))
    with pytest.raises(ValueError, match="dimension"):
        extract_skills([trajs[0], trajs[1][:, :3]], ClusterConfig(n_skills=2))
    with pytest.raises(ValueError, match="odd"):
        ClusterConfig(smoothing_window=6)
    with pytest.raises(ValueError, match="padding"):
        ClusterConfig(padding="reflect")
    with pytest.raises(ValueError, match="Unknown ClusterConfig keys"):
        ClusterConfig.from_dict({"n_skill": 3})
    with pytest.raises(ValueError, match="not fitted"):
        SkillClusterer(ClusterConfig()).predict(trajs)


def test_pipeline_from_dataset_with_state_embedder():
    """Trajectories -> 'state' embedder -> extract_skills: the ablation path needs no weights."""
    from sb3_extract.offline import Trajectory, TrajectoryDataset, embed_dataset, make_embedder, validate

    trajs, truth = _skill_trajectories(n_traj=4, dim=6, seed=5)
    ds = TrajectoryDataset([Trajectory(e, np.zeros((len(e), 2)), name=f"d{i}") for i, e in enumerate(trajs)])
    ds = validate(ds, min_length=ClusterConfig().smoothing_window)
    embeddings = embed_dataset(ds, make_embedder("state"), progress=False)
    result = extract_skills(embeddings, ClusterConfig(n_skills=3, min_segment_length=4))
    assert [len(lab) for lab in result.labels] == ds.lengths.tolist()
    # three planted phases per trajectory -> three segments each, all at least 4 steps long
    assert len(result.segments) == 3 * len(ds) and min(len(s) for s in result.segments) >= 4
    assert result.stats["n_short_segments"] == 0
