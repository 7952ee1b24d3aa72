"""Skills from given per-step labels (e.g. a dataset's subtask annotations) instead of clustering, and skills split
into parts.

EXTRACT finds its skills without labels (:mod:`sb3_extract.offline.cluster`). Where a dataset is annotated, the
annotation gives an *oracle* extraction: what the unsupervised one could at best recover, and so the measure of
what the clustering costs (``benchmarks/linear_code_replay.py --extraction``, ``skill_replay.py --per-subtask``).

A long segment runs for several skill windows (``max_len`` steps each). :func:`split_into_parts` gives each window
of a segment its own skill: piece ``j`` (steps ``start + j * max_len`` to ``start + (j + 1) * max_len``) of a
segment of skill ``k`` becomes skill

.. math::

    k' = k \\cdot P + \\min(j, P - 1)

for ``P = parts``, so a decoder no longer has to tell the first window of a skill from its third by its argument
alone, and the policy picks "the burner's approach" and "its knob turn" as two skills. ``parts = 1`` leaves the
segments as they are. The last part holds every later window (``start + (P - 1) * max_len`` to the segment's end).

A scripted expert's labels name the subtask it is working on, so the steps after a subtask's reward (putting the
object down, backing off) still carry that subtask's label, while an RL agent's next skill starts at the reward.
:func:`labels_until_reward` moves every boundary to the reward: step ``t`` belongs to the next subtask rewarded at or
after ``t``, so a skill of the next subtask starts where the env says the last one is done.
:func:`finish_labels` gives those steps skills of their own instead: label ``n + k`` ("finish ``k``") for the steps
after subtask ``k``'s reward that still carry ``k``'s label.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_extract.offline.cluster import ClusterConfig, ExtractionResult, Segment, _length_histograms, segment

__all__ = ["extraction_from_labels", "extraction_in_parts", "finish_labels", "labels_until_reward", "split_into_parts"]


def _episode_arrays(labels: np.ndarray, rewarded: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One episode's labels and reward flags as arrays, checked to be 1-d and of one length."""
    labels, rewarded = np.asarray(labels), np.asarray(rewarded, dtype=bool)
    if labels.shape != rewarded.shape or labels.ndim != 1:
        raise ValueError(f"labels and rewarded must be 1-d arrays of one length, got {labels.shape} and "
                         f"{rewarded.shape}")
    return labels, rewarded


def labels_until_reward(labels: np.ndarray, rewarded: np.ndarray) -> np.ndarray:
    """Per-step labels whose boundaries are the reward steps: step ``t`` takes the label at the first rewarded step
    ``r >= t`` (the subtask done next); steps after the last reward keep their own labels.

    :param labels: ``(T,)`` integer labels of one episode (the subtask being worked on at each step)
    :param rewarded: ``(T,)`` booleans, ``True`` at the steps whose transition completes a subtask
    :return: ``(T,)`` relabelled copy
    """
    labels, rewarded = _episode_arrays(labels, rewarded)
    out = labels.copy()
    start = 0
    for step in np.flatnonzero(rewarded):
        out[start : step + 1] = labels[step]
        start = step + 1
    return out


def finish_labels(labels: np.ndarray, rewarded: np.ndarray, n_labels: int) -> np.ndarray:
    """Per-step labels where the steps after each reward that still carry the rewarded step's label ``k`` (the expert
    finishing its subtask: putting an object down, backing off) become label ``n_labels + k``.

    :param labels: ``(T,)`` integer labels in ``[0, n_labels)`` of one episode
    :param rewarded: ``(T,)`` booleans, ``True`` at the steps whose transition completes a subtask
    :param n_labels: the number of labels (the result has ``2 * n_labels``)
    :return: ``(T,)`` relabelled copy
    """
    labels, rewarded = _episode_arrays(labels, rewarded)
    out = labels.copy()
    for step in np.flatnonzero(rewarded):
        t = step + 1
        while t < len(labels) and labels[t] == labels[step] and not rewarded[t]:
            out[t] = n_labels + labels[step]
            t += 1
    return out


def split_into_parts(segments: Sequence[Segment], max_len: int, parts: int) -> list[Segment]:
    """Cut every segment into ``max_len``-step pieces from its start, piece ``j`` of skill ``k`` becoming skill
    ``k * parts + min(j, parts - 1)`` (the pieces from the last part on stay one segment).

    :param segments: segments of skills ``0..K-1``
    :param max_len: the skills' window length (the skill model's ``max_len``)
    :param parts: ``P``, parts per skill (``1``: the segments unchanged)
    :return: segments of skills ``0..K * P - 1``, in the input's order
    """
    if max_len < 1:
        raise ValueError(f"max_len must be >= 1, got {max_len}")
    if parts < 1:
        raise ValueError(f"parts must be >= 1, got {parts}")
    out: list[Segment] = []
    for seg in segments:
        for part in range(parts):
            start = seg.start + part * max_len
            if start >= seg.end:
                break
            end = seg.end if part == parts - 1 else min(seg.end, start + max_len)
            out.append(Segment(seg.trajectory, start, end, seg.skill * parts + part))
    return out


def extraction_from_labels(
    labels: Sequence[np.ndarray], n_labels: int, max_len: int = 30, parts: int = 1, min_segment_length: int = 1
) -> ExtractionResult:
    """An extraction whose skills are given: one skill per label value (per label and part with ``parts > 1``).

    :param labels: per trajectory ``(T_i,)`` integer labels in ``0..n_labels-1``, one per action
    :param n_labels: the number of label values (skills before the split into parts)
    :param max_len: the skills' window length, for :func:`split_into_parts`
    :param parts: parts per label (see :func:`split_into_parts`)
    :param min_segment_length: runs of one label shorter than this are dropped (as the clustering's segments)
    :return: an :class:`~sb3_extract.offline.cluster.ExtractionResult` with ``n_labels * parts`` skills, per-step
        labels that name each step's skill, and no clusterer (it cannot label new demonstrations)
    """
    if n_labels < 1:
        raise ValueError(f"n_labels must be >= 1, got {n_labels}")
    checked = []
    for i, lab in enumerate(labels):
        lab = np.asarray(lab)
        if lab.ndim != 1 or not np.issubdtype(lab.dtype, np.integer):
            raise ValueError(f"Labels of trajectory {i} must be a 1-d integer array, got {lab.dtype} {lab.shape}")
        if len(lab) and (lab.min() < 0 or lab.max() >= n_labels):
            raise ValueError(f"Labels of trajectory {i} lie in [{lab.min()}, {lab.max()}], outside 0..{n_labels - 1}: "
                             "give every step a label (e.g. the subtask it works towards)")
        checked.append(lab.astype(np.int64))
    runs = segment(checked, ClusterConfig(n_skills=n_labels, min_segment_length=min_segment_length))
    whole = ExtractionResult(labels=checked, segments=runs, clusterer=None,
                             stats={"source": "labels", "n_labels": n_labels, "n_skills": n_labels})
    return extraction_in_parts(whole, max_len, parts)


def extraction_in_parts(extraction: ExtractionResult, max_len: int, parts: int) -> ExtractionResult:
    """An extraction's segments cut into parts (:func:`split_into_parts`), e.g. K-means skills
    (:func:`~sb3_extract.offline.cluster.extract_skills`) whose segments run for several skill windows.

    :param extraction: an extraction of ``K`` skills
    :param max_len: the skills' window length
    :param parts: parts per skill
    :return: an extraction of ``K * parts`` skills whose per-step labels name each step's skill (steps of no segment
        keep part 0 of their label) and whose stats keep the input's under ``"before_parts"``. It has no clusterer:
        a clusterer labels new demonstrations with the ``K`` skills, not with their parts.
    """
    segments = split_into_parts(extraction.segments, max_len, parts)
    step_labels = [np.asarray(lab, dtype=np.int64) * parts for lab in extraction.labels]
    for seg in segments:
        step_labels[seg.trajectory][seg.start : seg.end] = seg.skill
    n_skills = extraction.n_skills * parts
    stats = {"source": extraction.stats.get("source", "clustering"), "parts": parts, "max_len": max_len,
             "n_skills": n_skills, "n_segments": len(segments), **_length_histograms(segments, n_skills)}
    if "n_labels" in extraction.stats:
        stats["n_labels"] = extraction.stats["n_labels"]
    if extraction.clusterer is not None:  # the clustering's own statistics (silhouette, timings, lengths)
        stats["before_parts"] = extraction.stats
    return ExtractionResult(labels=step_labels, segments=segments, clusterer=None, stats=stats)
