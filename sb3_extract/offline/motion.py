"""Clustering features that say which part of the scene a stretch of a trajectory moves (``diff='motion'``).

EXTRACT clusters the difference of each frame's embedding to the first frame's. With a state embedding that
difference is dominated by the arm, whose motion looks alike whichever object it goes for, so K-means clusters do
not follow the subtasks (``docs/benchmarks.md``, items 24 and 26). These features describe a step by *which
groups of embedding columns* (e.g. one object's joints each) move in a window around it. For a trajectory with
per-step embeddings :math:`x_t` (``t = 0..T-1``) and column groups :math:`g`:

.. math::

    m_{t,g} = \\sum_{j \\in g} |x_{t+1,j} - x_{t,j}|, \\qquad m_{T-1,g} = 0

    W_{t,g} = \\sum_{s=\\max(0, t-p)}^{\\min(T, t+h)-1} m_{s,g}

    f_{t,g} = \\frac{W_{t,g} / c_g}{\\epsilon + \\sum_{g'} W_{t,g'} / c_{g'}}

with ``p = motion_past`` steps before and ``h = motion_future`` steps from ``t`` on, :math:`c_g` the 99th percentile
of :math:`W_{\\cdot,g}` over the frames the clustering is fitted on (so a kettle's seven joints and a switch's one
weigh alike; a lower quantile lets the sensor noise of an object moved in only 3 % of the frames, the kitchen's
hinge cabinet, outweigh the others' motion), and :math:`\\epsilon` = ``motion_floor``. :math:`f_t` is each group's
share of the motion around ``t``: an approach to an object already takes that object's share from the motion that
follows it (the future window is the longer one), steps just after an object's motion keep its share for ``p``
steps, and steps around which nothing moves are near 0. The window looks ahead: this is an offline extraction of
recorded trajectories.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["MOTION_SCALE_QUANTILE", "group_motion", "motion_features", "motion_scale", "window_motion"]

#: quantile of the windowed motion that scales each group: high enough to reach the motion of a rarely moved object,
#: below the few fastest frames
MOTION_SCALE_QUANTILE = 99.0


def group_motion(embedding: np.ndarray, groups: Sequence[Sequence[int]] | None) -> np.ndarray:
    """Per-step motion of each column group, :math:`m_{t,g}`, ``(T, G)`` float64 (each column its own group when
    ``groups`` is None); the last step's is 0."""
    step = np.abs(np.diff(np.asarray(embedding, dtype=np.float64), axis=0, append=embedding[-1:]))
    if groups is None:
        return step
    return np.stack([step[:, list(group)].sum(axis=1) for group in groups], axis=1)


def window_motion(motion: np.ndarray, past: int, future: int) -> np.ndarray:
    """:math:`W_{t,g}`: the motion summed over steps ``t - past`` to ``t + future - 1`` (cut at the trajectory's ends)."""
    total = np.vstack([np.zeros((1, motion.shape[1])), np.cumsum(motion, axis=0)])
    steps = np.arange(len(motion))
    return total[np.minimum(steps + future, len(motion))] - total[np.maximum(steps - past, 0)]


def motion_scale(windows: list[np.ndarray]) -> np.ndarray:
    """:math:`c_g`: the 99th percentile of each group's windowed motion over all frames (1 for a group that never
    moves, so it stays 0 instead of dividing by 0)."""
    scale = np.percentile(np.concatenate(windows), MOTION_SCALE_QUANTILE, axis=0)
    return np.where(scale > 0, scale, 1.0)


def motion_features(
    embeddings: list[np.ndarray],
    groups: Sequence[Sequence[int]] | None,
    past: int,
    future: int,
    floor: float,
    scale: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The stacked features :math:`f_t` of all trajectories (see the module docstring).

    :param embeddings: per trajectory ``(T_i, D)`` embeddings
    :param groups: column groups (indices into ``D``); None: every column its own group
    :param past: ``p``, steps before ``t`` in the window
    :param future: ``h``, steps from ``t`` on in the window
    :param floor: :math:`\\epsilon`, added to the denominator so that still stretches stay near 0
    :param scale: :math:`c_g` fitted before (labelling new trajectories); None: fitted on these trajectories
    :return: ``(features (N, G) float32, scale (G,) float64)``
    """
    dim = embeddings[0].shape[1]
    if groups is not None:
        bad = sorted({j for group in groups for j in group if not 0 <= j < dim})
        if bad:
            raise ValueError(f"motion_groups name columns {bad} but the embeddings have {dim} columns (0..{dim - 1}): "
                             "give the groups as indices into the embedder's output")
    windows = [window_motion(group_motion(emb, groups), past, future) for emb in embeddings]
    if scale is None:
        scale = motion_scale(windows)
    elif len(scale) != windows[0].shape[1]:
        raise ValueError(f"The fitted motion scale has {len(scale)} groups but these embeddings give "
                         f"{windows[0].shape[1]}: use the embedder and groups the clustering was fitted with")
    scaled = np.concatenate(windows) / scale
    shares = scaled / (floor + scaled.sum(axis=1, keepdims=True))
    return shares.astype(np.float32), np.asarray(scale, dtype=np.float64)
