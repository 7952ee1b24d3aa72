"""Skills from given labels, and skills split into parts: segments by hand, persistence without a clusterer,
pretraining on them, bad input."""

import numpy as np
import pytest
from _offline_data import make_dataset, tiny_config

from sb3_extract.library import SkillLibrary
from sb3_extract.offline.cluster import Segment
from sb3_extract.offline.extraction_io import load_extraction, save_extraction
from sb3_extract.offline.labelled import (
    extraction_from_labels,
    finish_labels,
    labels_until_reward,
    split_into_parts,
)
from sb3_extract.offline.pretrain import pretrain_library


def test_split_into_parts_by_hand():
    segments = [Segment(0, 0, 70, 1), Segment(0, 70, 95, 0), Segment(1, 5, 65, 2)]
    parts = split_into_parts(segments, max_len=30, parts=2)
    # skill 1's 70 steps: its first 30 as part 0 (skill 2), the remaining 40 as part 1 (skill 3), since P = 2
    assert parts == [Segment(0, 0, 30, 2), Segment(0, 30, 70, 3), Segment(0, 70, 95, 0),
                     Segment(1, 5, 35, 4), Segment(1, 35, 65, 5)]
    three = split_into_parts(segments, max_len=30, parts=3)
    assert [(s.start, s.end, s.skill) for s in three if s.trajectory == 0] == [(0, 30, 3), (30, 60, 4), (60, 70, 5),
                                                                               (70, 95, 0)]
    assert split_into_parts(segments, max_len=30, parts=1) == segments
    for bad in ({"max_len": 0, "parts": 2}, {"max_len": 30, "parts": 0}):
        with pytest.raises(ValueError, match="must be >= 1"):
            split_into_parts(segments, **bad)


def test_extraction_from_labels_names_every_step_and_round_trips_without_a_clusterer(tmp_path):
    labels = [np.array([1] * 40 + [0] * 10), np.array([0] * 5 + [1] * 3 + [0] * 12)]
    result = extraction_from_labels(labels, n_labels=2, max_len=30, parts=2)
    assert result.clusterer is None
    assert [(s.trajectory, s.start, s.end, s.skill) for s in result.segments] == [
        (0, 0, 30, 2), (0, 30, 40, 3), (0, 40, 50, 0), (1, 0, 5, 0), (1, 5, 8, 2), (1, 8, 20, 0)]
    # every step labelled with the skill of its segment
    for seg in result.segments:
        assert np.all(result.labels[seg.trajectory][seg.start : seg.end] == seg.skill)
    assert result.stats["n_skills"] == 4 and result.stats["segments_per_skill"] == [3, 0, 2, 1]
    # short runs dropped as the clustering drops them; their steps keep part 0 of their label
    dropped = extraction_from_labels(labels, n_labels=2, max_len=30, parts=2, min_segment_length=4)
    assert Segment(1, 5, 8, 2) not in dropped.segments and dropped.labels[1][6] == 2

    save_extraction(result, tmp_path / "ext", {"dataset": "labels"})
    assert not (tmp_path / "ext" / "clustering.npz").exists()
    loaded, meta = load_extraction(tmp_path / "ext")
    assert loaded.clusterer is None and loaded.segments == result.segments and meta["dataset"] == "labels"
    for a, b in zip(loaded.labels, result.labels, strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_labels_name_the_problem():
    with pytest.raises(ValueError, match="outside 0..1"):
        extraction_from_labels([np.array([0, 1, -1])], n_labels=2)
    with pytest.raises(ValueError, match="outside 0..1"):
        extraction_from_labels([np.array([0, 2])], n_labels=2)
    with pytest.raises(ValueError, match="1-d integer"):
        extraction_from_labels([np.array([0.0, 1.0])], n_labels=2)
    with pytest.raises(ValueError, match="n_labels"):
        extraction_from_labels([np.array([0])], n_labels=0)


def test_a_library_pretrains_on_labelled_skills_with_parts(tmp_path):
    dataset = make_dataset(n_traj=6, length=24)
    # two labels per trajectory, as a subtask annotation gives them; windows of 8 steps, 2 parts each: 4 skills
    labels = [np.repeat([0, 1], [len(t) // 2, len(t) - len(t) // 2]) for t in dataset]
    extraction = extraction_from_labels(labels, n_labels=2, max_len=8, parts=2)
    library = pretrain_library(dataset, extraction, tiny_config(epochs=2, max_len=8), tmp_path / "run")
    loaded = SkillLibrary.load(tmp_path / "run" / "library")
    assert library.n_skills == loaded.n_skills == 4 and loaded.clustering is None
    assert loaded.stats["pretrain"]["segments_per_skill"] == [6, 6, 6, 6]
    # a label whose last part never occurs keeps its skill: the library has n_labels * parts skills all the same
    short = [np.repeat([0, 1], [len(t) - 4, 4]) for t in dataset]
    library = pretrain_library(dataset, extraction_from_labels(short, n_labels=2, max_len=8, parts=2),
                               tiny_config(epochs=1, max_len=8), tmp_path / "short")
    assert library.n_skills == 4 and library.stats["pretrain"]["segments_per_skill"][3] == 0


def test_labels_until_reward_moves_each_boundary_to_the_reward():
    # the expert works on subtask 5 until step 5, but the env rewards it at step 3: steps 4-5 go to subtask 6,
    # whose reward comes at step 8; the tail after the last reward keeps its labels
    labels = np.array([5, 5, 5, 5, 5, 5, 6, 6, 6, 6, 2, 2])
    rewarded = np.zeros(12, dtype=bool)
    rewarded[[3, 8]] = True
    assert labels_until_reward(labels, rewarded).tolist() == [5, 5, 5, 5, 6, 6, 6, 6, 6, 6, 2, 2]
    assert labels_until_reward(labels, np.zeros(12, dtype=bool)).tolist() == labels.tolist()
    with pytest.raises(ValueError, match="one length"):
        labels_until_reward(labels, rewarded[:5])


def test_finish_labels_give_the_steps_after_a_reward_their_own_label():
    labels = np.array([5, 5, 5, 5, 5, 5, 6, 6, 6, 6, 2, 2])
    rewarded = np.zeros(12, dtype=bool)
    rewarded[[3, 8]] = True
    # steps 4-5 finish subtask 5 (label 7 + 5), step 9 finishes subtask 6; the next subtask's own steps keep theirs
    assert finish_labels(labels, rewarded, n_labels=7).tolist() == [5, 5, 5, 5, 12, 12, 6, 6, 6, 13, 2, 2]
    with pytest.raises(ValueError, match="one length"):
        finish_labels(labels, rewarded[:5], n_labels=7)
