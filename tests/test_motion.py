"""Motion-share clustering features (``ClusterConfig(diff='motion')``): the equation by hand, skills that follow which
object moves where state differences do not, the fitted scale reused and saved, bad input, parts of clustered skills."""

import numpy as np
import pytest
from sklearn.metrics import normalized_mutual_info_score

from sb3_extract.envs.kitchen import ALL_SUBTASKS, OBS_DIM, SUBTASK_INDICES, subtask_object_columns
from sb3_extract.offline import ClusterConfig, SkillClusterer, extract_skills
from sb3_extract.offline.extraction_io import load_extraction, save_extraction
from sb3_extract.offline.labelled import extraction_in_parts
from sb3_extract.offline.motion import group_motion, motion_features, window_motion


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
