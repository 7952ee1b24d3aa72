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

with ``p = motion_past`` steps before and ``h = motion_future`` steps from ``t`` on,
:math:`c_g = \\max(q_{99}(W_{\\cdot,g}), \\phi \\, \\mathrm{median}_{g'} q_{99}(W_{\\cdot,g'}))` with the 99th
percentile over the frames the clustering is fitted on (so a kettle's seven joints and a switch's one weigh alike; a
lower quantile lets the sensor noise of an object moved in only 3 % of the frames, the kitchen's hinge cabinet,
outweigh the others' motion) and :math:`\\phi` = ``MOTION_SCALE_FLOOR`` (a group that barely ever moves, such as a
knob the arm only bumps, would otherwise weigh its bumps as much as another object's use), and :math:`\\epsilon` =
``motion_floor``. :math:`f_t` is each group's share of the motion around ``t``: an approach to an object already takes
that object's share from the motion that follows it (the future window is the longer one), steps just after an
object's motion keep its share for ``p`` steps, and steps around which nothing moves are near 0. The window looks
ahead: this is an offline extraction of recorded trajectories.

``motion_groups='auto'`` finds the groups from the data (:func:`find_motion_groups`): the columns of one object move
together and those of different objects at different times. A column *moves* when its net displacement over the
window, :math:`D_{t,j} = |x_{\\min(T-1, t+h),j} - x_{\\max(0, t-p),j}|`, has a 99th percentile above
``MOTION_SIGNAL_RATIO`` times its median (white sensor noise alone gives 3.8 whatever the window, an object moved in a
few percent of the frames hundreds or more). Moving columns are joined by average-linkage clustering of the
correlations, over all frames, of their windowed motion above its noise level, :math:`\\max(0, W_{t,j} - q_{10}(W_{\\cdot,j}))`
(the 10th percentile: a column is still at least a tenth of the time), cut at ``MOTION_GROUP_MIN_CORRELATION``. Columns
that never move beyond their noise are left out: summed into a group they would add only noise, and alone, scaled by
their own :math:`c_g`, their noise would weigh as much as an object's motion. So are columns that move most of the time
(an arm's joints: their median displacement is large): the groups are of columns that are still most of the time and
move now and then, as a scene's objects do. On the kitchen's data (``benchmarks/results/experiments/
motion_skills_2026-12-24``, section 7) it finds the subtasks' objects as ``subtask_object_columns()`` groups them, less
the hinge cabinet's still door, and leaves out the robot's joints.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "MOTION_GROUP_MIN_CORRELATION",
    "MOTION_NOISE_QUANTILE",
    "MOTION_SCALE_FLOOR",
    "MOTION_SCALE_QUANTILE",
    "MOTION_SIGNAL_RATIO",
    "find_motion_groups",
    "group_motion",
    "groups_from_columns",
    "groups_to_columns",
    "motion_features",
    "motion_scale",
    "window_motion",
]

#: quantile of the windowed motion that scales each group: high enough to reach the motion of a rarely moved object,
#: below the few fastest frames
MOTION_SCALE_QUANTILE = 99.0
#: no group's scale below this fraction of the groups' median scale: on the kitchen's 21 object positions the two knobs
#: no subtask turns (99th percentiles 0.006-0.019, the moved objects' 0.48-2.5) took a cluster of their own without it
#: (NMI with the subtask labels 0.754 instead of 0.80); the subtasks' objects stay far above it
MOTION_SCALE_FLOOR = 0.2
#: quantile of a column's windowed motion taken as its noise level (``motion_groups='auto'``)
MOTION_NOISE_QUANTILE = 10.0
#: a column moves when the 99th percentile of its net displacement over the window is this many times the median; on
#: the kitchen's data the still hinge door's column gives 3.1, white noise 3.8, the subtasks' objects 1,000 or more
MOTION_SIGNAL_RATIO = 10.0
#: moving columns whose windowed motion correlates at least this much (average linkage) form one group; on the kitchen's
#: data the columns of one object correlate 0.94-1.00 and those of different objects -0.26 to 0.02
MOTION_GROUP_MIN_CORRELATION = 0.5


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
    """:math:`c_g`: the 99th percentile of each group's windowed motion over all frames, at least ``MOTION_SCALE_FLOOR``
    times the groups' median of it (1 where all of that is 0: a group that never moves stays 0 instead of dividing by
    0)."""
    scale = np.percentile(np.concatenate(windows), MOTION_SCALE_QUANTILE, axis=0)
    scale = np.maximum(scale, MOTION_SCALE_FLOOR * np.median(scale))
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


def find_motion_groups(embeddings: list[np.ndarray], past: int, future: int) -> tuple[tuple[int, ...], ...]:
    """Column groups that move together, found from the data (``motion_groups='auto'``; see the module docstring).

    :param embeddings: per trajectory ``(T_i, D)`` embeddings
    :param past: ``p``, steps before ``t`` in the window
    :param future: ``h``, steps from ``t`` on in the window
    :return: groups of column indices, each sorted, ordered by their first column; still columns are in none
    """
    from scipy.cluster.hierarchy import fcluster, linkage

    displacement = np.concatenate([_net_displacement(np.asarray(emb, dtype=np.float64), past, future)
                                   for emb in embeddings])
    peak = np.percentile(displacement, MOTION_SCALE_QUANTILE, axis=0)
    moving = np.flatnonzero((peak > 0) & (peak > MOTION_SIGNAL_RATIO * np.median(displacement, axis=0)))
    if len(moving) == 0:
        raise ValueError(f"No column of the {displacement.shape[1]}-d embedding moves beyond its noise (99th percentile "
                         f"of its net displacement over the window > {MOTION_SIGNAL_RATIO:g} x its median): "
                         "motion_groups='auto' needs columns that are still most of the time and move now and then "
                         "(objects' state columns), else give motion_groups as lists of column indices")
    if len(moving) == 1:
        return ((int(moving[0]),),)
    windows = np.concatenate([window_motion(group_motion(emb, None)[:, moving], past, future) for emb in embeddings])
    above_noise = np.maximum(windows - np.percentile(windows, MOTION_NOISE_QUANTILE, axis=0), 0.0)
    tree = linkage(above_noise.T, method="average", metric="correlation")
    labels = fcluster(tree, t=1.0 - MOTION_GROUP_MIN_CORRELATION, criterion="distance")
    groups = [tuple(int(j) for j in moving[labels == label]) for label in np.unique(labels)]
    return tuple(sorted(groups))


def _net_displacement(embedding: np.ndarray, past: int, future: int) -> np.ndarray:
    """:math:`D_{t,j}`: each column's displacement from step ``t - past`` to ``t + future`` (cut at the ends)."""
    steps = np.arange(len(embedding))
    return np.abs(embedding[np.minimum(steps + future, len(embedding) - 1)] - embedding[np.maximum(steps - past, 0)])


def groups_to_columns(groups: Sequence[Sequence[int]], dim: int) -> np.ndarray:
    """Each of ``dim`` columns' group index, -1 for a column in none (how a clusterer saves fitted groups)."""
    of_column = np.full(dim, -1, dtype=np.int64)
    for g, group in enumerate(groups):
        of_column[list(group)] = g
    return of_column


def groups_from_columns(of_column: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """The inverse of :func:`groups_to_columns`."""
    of_column = np.asarray(of_column, dtype=np.int64)
    return tuple(tuple(int(j) for j in np.flatnonzero(of_column == g)) for g in range(int(of_column.max()) + 1))
