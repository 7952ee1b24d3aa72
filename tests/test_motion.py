"""Motion-share clustering features (``ClusterConfig(diff='motion')``): the equation by hand, skills that follow which
object moves where state differences do not, the fitted scale reused and saved, bad input, parts of clustered skills,
column groups found from the data (``motion_groups='auto'``)."""

import numpy as np
import pytest
from sklearn.metrics import normalized_mutual_info_score

from sb3_extract.envs.kitchen import ALL_SUBTASKS, OBS_DIM, SUBTASK_INDICES, subtask_object_columns
from sb3_extract.offline import ClusterConfig, SkillClusterer, extract_skills
from sb3_extract.offline.extraction_io import load_extraction, save_extraction
from sb3_extract.offline.labelled import extraction_in_parts
from sb3_extract.offline.motion import (
    MOTION_SCALE_FLOOR,
    find_motion_groups,
    group_motion,
    groups_from_columns,
    groups_to_columns,
    motion_features,
    window_motion,
)


def test_motion_features_by_hand():
    # columns 0-1 are one group (object A), column 2 another (object B)
    emb = np.array([[0, 0, 0], [1, 1, 0], [1, 1, 0], [1, 1, 2], [1, 1, 2]], dtype=np.float32)
    groups = [[0, 1], [2]]
    motion = group_motion(emb, groups)
    np.testing.assert_allclose(motion, [[2, 0], [0, 0], [0, 2], [0, 0], [0, 0]])  # |x_{t+1} - x_t|, last step 0
    windows = window_motion(motion, past=1, future=2)  # steps t-1 .. t+1
    np.testing.assert_allclose(windows, [[2, 0], [2, 2], [0, 2], [0, 2], [0, 0]])
    features, scale = motion_features([emb], groups, past=1, future=2, floor=0.5, scale=np.array([2.0, 4.0]))
    np.testing.assert_allclose(scale, [2.0, 4.0])  # given, not refitted
    w = windows / [2.0, 4.0]
    np.testing.assert_allclose(features, w / (0.5 + w.sum(1, keepdims=True)), rtol=1e-6)
    # fitted: each group's 99th percentile of its windowed motion, 1 for a group that never moves
    _, fitted = motion_features([emb, np.zeros((4, 3), np.float32)], groups, 1, 2, 0.5)
    np.testing.assert_allclose(fitted, np.percentile(np.vstack([windows, np.zeros((4, 2))]), 99.0, axis=0))
    _, still = motion_features([np.zeros((4, 3), np.float32)], groups, 1, 2, 0.5)
    np.testing.assert_array_equal(still, [1.0, 1.0])
    # a group that barely moves is scaled as if it moved MOTION_SCALE_FLOOR times the groups' median
    bumped = np.zeros((40, 3), np.float32)
    bumped[10:20, :2] = np.arange(10)[:, None]  # group 0 moves 1 per step
    bumped[30, 2] = 1e-3  # group 1 is bumped once
    _, floored = motion_features([bumped], groups, 1, 2, 0.5)
    peaks = np.percentile(window_motion(group_motion(bumped, groups), 1, 2), 99.0, axis=0)
    assert peaks[1] < MOTION_SCALE_FLOOR * np.median(peaks)
    np.testing.assert_allclose(floored, [peaks[0], MOTION_SCALE_FLOOR * np.median(peaks)])


def _arm_and_objects(n_traj=8, seed=0):
    """Trajectories with a 3-d arm that moves all the time (its largest swings during approaches) and two objects
    (columns 3-4 and 5) that it moves in turn, in a random order: the truth is which object the current stretch is for.
    """
    rng = np.random.default_rng(seed)
    trajs, truth = [], []
    for _ in range(n_traj):
        rows, labels, state = [], [], np.zeros(6)
        for obj in rng.permutation([0, 0, 1, 1]):
            columns = [3, 4] if obj == 0 else [5]
            approach, move = rng.integers(15, 25), rng.integers(15, 25)
            target = rng.normal(size=3) * 3  # where the object is: the arm goes there at any stage
            for t in range(approach + move):
                state[:3] += (target - state[:3]) * 0.2 + rng.normal(scale=0.05, size=3)
                if t >= approach:
                    state[columns] += 0.1
                rows.append(state.copy())
                labels.append(obj)
        trajs.append(np.asarray(rows, dtype=np.float32))
        truth.append(np.asarray(labels))
    return trajs, truth


def test_motion_skills_follow_the_moved_object_where_state_differences_do_not():
    trajs, truth = _arm_and_objects()
    flat_truth = np.concatenate(truth)
    # the future window about an approach long (15-25 steps), as the kitchen's 60 for its longer approaches
    motion = extract_skills(trajs, ClusterConfig(n_skills=2, diff="motion", motion_past=2, motion_future=20,
                                                 motion_groups=[[3, 4], [5]], silhouette_sample_size=0))
    first = extract_skills(trajs, ClusterConfig(n_skills=2, silhouette_sample_size=0))
    by_motion = normalized_mutual_info_score(flat_truth, np.concatenate(motion.labels))
    by_state = normalized_mutual_info_score(flat_truth, np.concatenate(first.labels))
    flat_motion = np.concatenate(motion.labels)
    assert by_motion > 0.75, by_motion
    assert max(np.mean(flat_motion == flat_truth), np.mean(flat_motion != flat_truth)) > 0.95
    assert by_state < 0.3, by_state
    assert motion.clusterer.dim == 2  # one feature per group
    assert motion.stats["fit"]["n_frames"] == len(flat_truth)  # no duplicated first rows for motion features


def test_motion_clusterer_reuses_its_fitted_scale_and_round_trips(tmp_path):
    trajs, _ = _arm_and_objects(seed=1)
    config = ClusterConfig(n_skills=2, diff="motion", motion_groups=[[3, 4], [5]], motion_future=30)
    clusterer = SkillClusterer(config).fit(trajs)
    scale = clusterer.motion_scale.copy()
    new, _ = _arm_and_objects(n_traj=2, seed=5)
    before = clusterer.predict(new)
    np.testing.assert_array_equal(clusterer.motion_scale, scale)  # labelling new demos does not refit the scale
    # the same demos scaled 10x in object motion: a refitted scale would undo it, the fitted one does not
    scaled = [np.hstack([t[:, :3], 10 * t[:, 3:]]) for t in new]
    np.testing.assert_allclose(clusterer.features(scaled).sum(1).mean(), clusterer.features(new).sum(1).mean(),
                               atol=0.1)  # shares stay shares
    loaded = SkillClusterer.load(clusterer.save(tmp_path / "clusterer"))
    assert loaded.config == config and loaded.config.motion_groups == ((3, 4), (5,))
    np.testing.assert_array_equal(loaded.motion_scale, scale)
    for x, y in zip(loaded.predict(new), before, strict=True):
        np.testing.assert_array_equal(x, y)
    arrays = clusterer.to_arrays()
    del arrays["motion_scale"]
    with pytest.raises(ValueError, match="motion_scale"):
        SkillClusterer.from_arrays(arrays)
    with pytest.raises(ValueError, match="no fitted motion scale"):
        SkillClusterer(config).features(new)


def test_motion_bad_input():
    with pytest.raises(ValueError, match="diff must be"):
        ClusterConfig(diff="velocity")
    with pytest.raises(ValueError, match="motion_future"):
        ClusterConfig(diff="motion", motion_future=0)
    with pytest.raises(ValueError, match="motion_groups"):
        ClusterConfig(diff="motion", motion_groups=[[0], []])
    trajs, _ = _arm_and_objects(n_traj=2)
    with pytest.raises(ValueError, match=r"columns \[6\].*6 columns"):
        extract_skills(trajs, ClusterConfig(n_skills=2, diff="motion", motion_groups=[[5, 6]]))
    clusterer = SkillClusterer(ClusterConfig(n_skills=2, diff="motion", motion_groups=[[3, 4], [5]])).fit(trajs)
    clusterer.config = ClusterConfig(n_skills=2, diff="motion", motion_groups=[[3], [4], [5]])
    with pytest.raises(ValueError, match="2 groups but these embeddings give 3"):
        clusterer.predict(trajs)


def test_clustered_skills_in_parts_name_every_step_and_round_trip(tmp_path):
    trajs, _ = _arm_and_objects(seed=2)
    whole = extract_skills(trajs, ClusterConfig(n_skills=2, diff="motion", motion_groups=[[3, 4], [5]]))
    parts = extraction_in_parts(whole, max_len=10, parts=3)
    assert parts.n_skills == 6 and parts.clusterer is None
    assert parts.stats["before_parts"]["n_segments"] == len(whole.segments)
    assert len(parts.segments) > len(whole.segments)
    for seg in parts.segments:
        assert seg.skill // 3 == whole.labels[seg.trajectory][seg.start]  # a part of the cluster it was cut from
        assert (parts.labels[seg.trajectory][seg.start : seg.end] == seg.skill).all()
        assert seg.skill % 3 == 2 or len(seg) <= 10  # only the last part runs past one window
    loaded, _ = load_extraction(save_extraction(parts, tmp_path / "extraction", {"dataset": "synthetic"}))
    assert loaded.segments == parts.segments and loaded.n_skills == 6


def test_subtask_object_columns_are_the_objects_joints():
    columns, groups = subtask_object_columns()
    assert len(groups) == len(ALL_SUBTASKS) and max(columns) < OBS_DIM
    for task, group in zip(ALL_SUBTASKS, groups, strict=True):
        # the observation holds the robot's 9 positions and 9 velocities before the objects' qpos 9..29
        assert [columns[j] for j in group] == (SUBTASK_INDICES[task] + 9).tolist()
    assert subtask_object_columns(("kettle",)) == ((SUBTASK_INDICES["kettle"] + 9).tolist(), [list(range(7))])
    with pytest.raises(ValueError, match="distinct subtask names"):
        subtask_object_columns(("kettle", "kettle"))


def _objects_with_noise(n_traj=6, seed=0, still_noise=0.002):
    """Columns 0-2 one object (a position and two angles moved together, at its own scale each), column 3 another,
    column 4 a part that never moves (sensor noise only), column 5 a third object moved in about one episode in
    three; every column carries the noise."""
    rng = np.random.default_rng(seed)
    trajs = []
    for i in range(n_traj):
        rows, state = [], np.zeros(6)
        for obj in rng.permutation([0, 1, 0, 1] + ([2] if i % 3 == 0 else [])):
            for t in int(rng.integers(20, 40)) * [0] + int(rng.integers(10, 20)) * [1]:
                if t and obj == 0:
                    state[:3] += [0.05, 0.2, -0.01]
                elif t and obj == 1:
                    state[3] += 0.1
                elif t:
                    state[5] -= 0.3
                rows.append(state + rng.normal(scale=still_noise, size=6))
        trajs.append(np.asarray(rows, dtype=np.float32))
    return trajs


def test_find_motion_groups_joins_what_moves_together_and_leaves_out_still_columns():
    trajs = _objects_with_noise()
    assert find_motion_groups(trajs, past=2, future=10) == ((0, 1, 2), (3,), (5,))
    # exact zeros (no sensor noise) are still columns too, and the grouping does not depend on the window
    assert find_motion_groups(_objects_with_noise(still_noise=0.0), past=0, future=1) == ((0, 1, 2), (3,), (5,))
    of_column = groups_to_columns(((0, 1, 2), (3,), (5,)), dim=6)
    np.testing.assert_array_equal(of_column, [0, 0, 0, 1, -1, 2])
    assert groups_from_columns(of_column) == ((0, 1, 2), (3,), (5,))
    with pytest.raises(ValueError, match="No column of the 6-d embedding moves"):
        find_motion_groups([np.zeros((50, 6), np.float32)], past=2, future=10)


def test_auto_motion_groups_cluster_as_the_groups_they_find_and_are_saved(tmp_path):
    trajs = _objects_with_noise(seed=1)
    config = ClusterConfig(n_skills=3, diff="motion", motion_past=2, motion_future=10, motion_groups="auto")
    auto = extract_skills(trajs, config)
    given = extract_skills(trajs, ClusterConfig(n_skills=3, diff="motion", motion_past=2, motion_future=10,
                                                motion_groups=[[0, 1, 2], [3], [5]]))
    assert auto.clusterer.fitted_motion_groups == ((0, 1, 2), (3,), (5,))
    assert auto.stats["fit"]["motion_groups"] == [[0, 1, 2], [3], [5]]
    assert auto.clusterer.dim == 3  # one feature per found group
    for x, y in zip(auto.labels, given.labels, strict=True):
        np.testing.assert_array_equal(x, y)
    # labelling new demos keeps the fitted groups: in these the third object never moves, a refit would drop it
    new = [t for i, t in enumerate(_objects_with_noise(n_traj=6, seed=7)) if i % 3]
    assert (5,) not in find_motion_groups(new, 2, 10)
    loaded = SkillClusterer.load(auto.clusterer.save(tmp_path / "clusterer"))
    assert loaded.config == config and loaded.fitted_motion_groups == ((0, 1, 2), (3,), (5,))
    for x, y in zip(loaded.predict(new), auto.clusterer.predict(new), strict=True):
        np.testing.assert_array_equal(x, y)
    assert loaded.features(new).shape[1] == 3
    with pytest.raises(ValueError, match="found its groups on 6-d embeddings, these are 5-d"):
        loaded.predict([t[:, :5] for t in new])
    arrays = auto.clusterer.to_arrays()
    del arrays["motion_group_of_column"]
    with pytest.raises(ValueError, match="motion_group_of_column"):
        SkillClusterer.from_arrays(arrays)
    with pytest.raises(ValueError, match="lists of column indices, None or 'auto'"):
        ClusterConfig(diff="motion", motion_groups="objects")


def test_auto_motion_groups_from_the_command_line(tmp_path, capsys):
    import json

    from sb3_extract.cli import main
    from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset

    # an arm (columns 0-1) that moves at every step, then the objects of _objects_with_noise (columns 2-7)
    rng = np.random.default_rng(3)
    trajs = [np.hstack([np.cumsum(rng.normal(scale=0.1, size=(len(t), 2)), axis=0), t]).astype(np.float32)
             for t in _objects_with_noise(seed=2)]
    dataset = TrajectoryDataset([Trajectory(observations=t, actions=np.zeros((len(t), 2), np.float32), name=f"d{i}")
                                 for i, t in enumerate(trajs)], action_low=-np.ones(2), action_high=np.ones(2))
    dataset.to_npz(tmp_path / "objects.npz")
    args = ["extract", "--dataset", str(tmp_path / "objects.npz"), "--embedder", "state", "--n-skills", "3",
            "--diff", "motion", "--motion-groups", "auto", "--motion-past", "2", "--motion-future", "10",
            "--cache-dir", "none", "--no-progress-bar"]
    assert main([*args, "--out", str(tmp_path / "extraction")]) == 0
    meta = json.loads((tmp_path / "extraction" / "clustering.json").read_text())
    assert meta["config"]["motion_groups"] == "auto"
    assert meta["fit_info"]["motion_groups"] == [[2, 3, 4], [5], [7]]  # the arm and the still column left out
    still = TrajectoryDataset([Trajectory(observations=np.zeros((30, 2), np.float32), actions=np.zeros((30, 2),
                               np.float32), name="still")], action_low=-np.ones(2), action_high=np.ones(2))
    still.to_npz(tmp_path / "still.npz")
    assert main([*args[:2], str(tmp_path / "still.npz"), *args[3:], "--out", str(tmp_path / "none")]) == 2
    assert "No column of the 2-d embedding moves" in capsys.readouterr().err
