"""Skill segments -> padded, masked training windows for the skill model.

A segment ``(trajectory, start, end, skill)`` (``end`` exclusive) of length ``L`` gives one *window* per epoch:
the whole segment when ``L <= max_len``, otherwise ``max_len`` consecutive steps from a random offset ``o``
redrawn every epoch (:meth:`SkillWindows.set_epoch`). For window step ``t = 0..len-1`` the progress target is

.. math::

    l_t = \\frac{o + t + 1}{L}

so a window cut from the middle of a long segment still learns where in the skill it is. The priors see the
window's first observation ``s_{start + o}``.

Batches are built with array indexing over flat (concatenated) actions, never with a Python loop over time
steps: :class:`SkillWindows` takes a *list* of window indices in ``__getitem__`` (use it with a
``BatchSampler`` as the DataLoader's ``sampler`` and ``batch_size=None``) and returns the dict that
:meth:`sb3_extract.skill_model.SkillModel.loss` expects.

Observations given to the priors follow the library's observation spec (:mod:`sb3_extract.nets`):

* ``{"type": "vector"}``: the trajectory's ``observations``;
* ``{"type": "image", "shape": [3 * n, H, W]}``: the last ``n`` frames up to the window's first step, oldest
  first, channels first (channel ``3 * k + c`` is colour ``c`` of frame ``k``, as SB3's ``VecFrameStack`` +
  ``VecTransposeImage`` lay them out); steps before the trajectory's start repeat its first frame;
* ``{"type": "dict", "keys": {...}}`` with keys ``"state"`` (vector), ``"image"`` (as above) and ``"language"``
  (a per-trajectory vector, e.g. a sentence embedding of the instruction).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import torch as th
from torch.utils.data import Dataset

from sb3_extract.nets import ObsSpec

__all__ = ["SegmentLike", "SkillWindows", "batch_to", "check_segments", "obs_spec_for", "segments_to_array"]


class SegmentLike(Protocol):
    trajectory: int
    start: int
    end: int
    skill: int


def segments_to_array(segments: Sequence[SegmentLike] | np.ndarray) -> np.ndarray:
    """``(N, 4)`` int64 array of ``(trajectory, start, end, skill)`` records."""
    if isinstance(segments, np.ndarray):
        array = np.asarray(segments, dtype=np.int64)
    else:
        array = np.array([(s.trajectory, s.start, s.end, s.skill) for s in segments], dtype=np.int64)
    if array.size == 0:
        return np.zeros((0, 4), dtype=np.int64)
    if array.ndim != 2 or array.shape[1] != 4:
        raise ValueError(f"segments must be (N, 4) records (trajectory, start, end, skill), got shape {array.shape}")
    return array


def check_segments(segments: np.ndarray, lengths: np.ndarray, n_skills: int) -> None:
    """Raise a ``ValueError`` naming the first segment that does not fit the dataset or the number of skills."""
    if len(segments) == 0:
        raise ValueError("No skill segments to train on: the extraction produced no segments (is the dataset empty?).")
    traj, start, end, skill = segments.T
    problems = [
        ((traj < 0) | (traj >= len(lengths)), f"trajectory index outside [0, {len(lengths)})"),
        ((start < 0) | (end <= start), "empty or negative range (need 0 <= start < end)"),
        ((skill < 0) | (skill >= n_skills), f"skill id outside [0, {n_skills})"),
    ]
    for bad, why in problems:
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"Segment {i} {tuple(segments[i].tolist())}: {why}. Segments must come from this dataset.")
    too_long = end > lengths[traj]
    if too_long.any():
        i = int(np.flatnonzero(too_long)[0])
        raise ValueError(
            f"Segment {i} {tuple(segments[i].tolist())} ends after its trajectory ({lengths[traj[i]]} steps): "
            "the segments were extracted from a different dataset."
        )


def obs_spec_for(dataset: Any, obs_type: str = "vector", frame_stack: int = 4, language_dim: int = 0) -> ObsSpec:
    """The prior observation spec for a dataset.

    :param dataset: a ``TrajectoryDataset``
    :param obs_type: ``"vector"`` (observations), ``"image"`` (stacked frames) or ``"both"`` (a dict of the two)
    :param frame_stack: number of stacked frames ``n`` for image observations
    :param language_dim: if > 0, add a ``"language"`` vector key of this size (the spec becomes a dict)
    """
    if obs_type not in ("vector", "image", "both"):
        raise ValueError(f"obs_type must be 'vector', 'image' or 'both', got {obs_type!r}")
    keys: dict[str, ObsSpec] = {}
    if obs_type in ("vector", "both"):
        keys["state"] = {"type": "vector", "shape": [int(dataset.obs_dim)]}
    if obs_type in ("image", "both"):
        if not dataset.has_images:
            raise ValueError(
                f"obs_type={obs_type!r} needs images, but dataset {dataset.source!r} has none in every trajectory; "
                "render them first or use obs_type='vector'."
            )
        if frame_stack < 1:
            raise ValueError(f"frame_stack must be >= 1, got {frame_stack}")
        height, width, channels = tuple(dataset[0].images.shape[1:])
        keys["image"] = {"type": "image", "shape": [channels * frame_stack, int(height), int(width)]}
    if language_dim:
        keys["language"] = {"type": "vector", "shape": [int(language_dim)]}
    if len(keys) == 1 and "language" not in keys:
        return next(iter(keys.values()))
    return {"type": "dict", "keys": keys}


class _ObsGather:
    """Builds the first observations of a batch of windows from flat arrays / per-trajectory images."""

    def __init__(self, spec: ObsSpec, dataset: Any, flat_obs: np.ndarray, language: np.ndarray | None) -> None:
        self.spec = spec
        self.dataset = dataset
        self.flat_obs = flat_obs
        self.language = language
        self._check(spec, top=True)

    def _check(self, spec: ObsSpec, top: bool, key: str | None = None) -> None:
        kind = spec.get("type")
        if kind == "dict":
            if not top:
                raise ValueError("Nested dict observation specs are not supported")
            unknown = sorted(set(spec["keys"]) - {"state", "image", "language"})
            if unknown:
                raise ValueError(
                    f"Dict observation keys {unknown} cannot be built from a dataset: use 'state', 'image', 'language'"
                )
            for sub_key, sub in spec["keys"].items():
                self._check(sub, top=False, key=sub_key)
        elif kind == "vector" and key == "language":
            if self.language is None:
                raise ValueError("The observation spec has a 'language' key: pass one language embedding per trajectory")
            if self.language.shape != (len(self.dataset), int(np.prod(spec["shape"]))):
                raise ValueError(
                    f"language embeddings must have shape ({len(self.dataset)}, {int(np.prod(spec['shape']))}), "
                    f"got {self.language.shape}"
                )
        elif kind == "vector":
            if int(np.prod(spec["shape"])) != self.flat_obs.shape[1]:
                raise ValueError(
                    f"The observation spec wants {spec['shape']} vectors, "
                    f"the dataset has {self.flat_obs.shape[1]}-d observations"
                )
        elif kind == "image":
            channels, height, width = spec["shape"]
            if not self.dataset.has_images:
                raise ValueError("The observation spec wants images but the dataset has none (in every trajectory)")
            frame = tuple(self.dataset[0].images.shape[1:])
            if len(frame) != 3 or channels % frame[2] or (frame[0], frame[1]) != (height, width):
                raise ValueError(
                    f"Images of shape {frame} cannot be stacked into {spec['shape']} (channels-first, frames stacked on C); "
                    "resize the dataset's frames to the spec's size."
                )
        else:
            raise ValueError(f"Unknown observation spec type {kind!r}")

    def _images(self, spec: ObsSpec, traj: np.ndarray, local_start: np.ndarray) -> np.ndarray:
        channels, height, width = spec["shape"]
        frame_channels = int(self.dataset[0].images.shape[-1])
        n_stack = channels // frame_channels
        out = np.empty((len(traj), n_stack, frame_channels, height, width), dtype=np.uint8)
        back = np.arange(-n_stack + 1, 1)
        # one (lazy) read of n_stack frames per window; steps before the trajectory's start repeat frame 0
        for row, (i, t) in enumerate(zip(traj.tolist(), local_start.tolist(), strict=True)):
            frames = np.asarray(self.dataset[i].images[np.maximum(t + back, 0)])
            out[row] = frames.transpose(0, 3, 1, 2)
        return out.reshape(len(traj), channels, height, width)

    def _one(
        self, spec: ObsSpec, key: str | None, traj: np.ndarray, local_start: np.ndarray, flat_start: np.ndarray
    ) -> th.Tensor:
        if spec["type"] == "image":
            return th.from_numpy(self._images(spec, traj, local_start))
        if key == "language":
            assert self.language is not None
            return th.from_numpy(self.language[traj])
        return th.from_numpy(self.flat_obs[flat_start])

    def __call__(self, traj: np.ndarray, local_start: np.ndarray, flat_start: np.ndarray) -> th.Tensor | dict[str, th.Tensor]:
        if self.spec["type"] == "dict":
            return {key: self._one(sub, key, traj, local_start, flat_start) for key, sub in self.spec["keys"].items()}
        return self._one(self.spec, None, traj, local_start, flat_start)


class SkillWindows(Dataset):
    """One training window per skill segment, batched with array indexing.

    :param dataset: the ``TrajectoryDataset`` the segments index into
    :param segments: ``(trajectory, start, end, skill)`` records (``end`` exclusive)
    :param n_skills: number of skills K (segment labels must be in ``[0, K)``)
    :param max_len: maximum window length; longer segments give a random window of this length per epoch
    :param obs_spec: observation spec of the priors (see module docstring)
    :param seed: seed of the window offsets (the offsets of epoch ``e`` depend only on ``(seed, e)``)
    :param language: optional ``(n_trajectories, D)`` per-trajectory language embeddings (``"language"`` key)
    :param cond_dim: if > 0, ``batch["cond"]`` is the trajectory's language embedding (must have this size)
    :param step_obs: also give ``batch["step_obs"]``, the observation of every window step (B, T, ...), for
        closed-loop decoders (padding steps repeat the window's last observation)
    """

    def __init__(
        self,
        dataset: Any,
        segments: Sequence[SegmentLike] | np.ndarray,
        n_skills: int,
        max_len: int,
        obs_spec: ObsSpec,
        seed: int = 0,
        language: np.ndarray | None = None,
        cond_dim: int = 0,
        step_obs: bool = False,
    ) -> None:
        if max_len < 1:
            raise ValueError(f"max_len must be >= 1, got {max_len}")
        lengths = np.array([len(t) for t in dataset], dtype=np.int64)
        self.segments = segments_to_array(segments)
        check_segments(self.segments, lengths, n_skills)
        self.max_len = int(max_len)
        self.seed = int(seed)
        self.traj_offsets = np.concatenate([[0], np.cumsum(lengths)])
        # flat copies of the (small) action and observation arrays make window gathering one indexing op
        self.actions = np.concatenate([t.actions for t in dataset]).astype(np.float32, copy=False)
        flat_obs = np.concatenate([t.observations for t in dataset]).astype(np.float32, copy=False)
        self.language = None if language is None else np.asarray(language, dtype=np.float32)
        self.cond_dim = int(cond_dim)
        self.step_obs = bool(step_obs)
        if self.cond_dim and (self.language is None or self.language.shape != (len(dataset), self.cond_dim)):
            raise ValueError(f"cond_dim={cond_dim} needs language embeddings of shape ({len(dataset)}, {cond_dim})")
        self.gather_obs = _ObsGather(obs_spec, dataset, flat_obs, self.language)
        self.seg_len = self.segments[:, 2] - self.segments[:, 1]
        self.win_len = np.minimum(self.seg_len, self.max_len)
        self.offsets = np.zeros(len(self.segments), dtype=np.int64)
        self.set_epoch(0)

    def set_epoch(self, epoch: int) -> None:
        """Redraw the random window offsets of segments longer than ``max_len`` for this epoch."""
        rng = np.random.default_rng([self.seed, int(epoch)])
        slack = self.seg_len - self.win_len  # >= 0; offsets are uniform in [0, slack]
        self.offsets = np.floor(rng.random(len(self.segments)) * (slack + 1)).astype(np.int64)

    def __len__(self) -> int:
        return len(self.segments)

    def __getitem__(self, indices: int | Sequence[int] | np.ndarray) -> dict[str, Any]:
        idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        traj, seg_start, _, skill = self.segments[idx].T
        offset, length, seg_len = self.offsets[idx], self.win_len[idx], self.seg_len[idx]
        local_start = seg_start + offset
        flat_start = self.traj_offsets[traj] + local_start
        steps = np.arange(int(length.max()))
        mask = steps[None] < length[:, None]
        gather = flat_start[:, None] + np.minimum(steps[None], length[:, None] - 1)
        actions = self.actions[gather] * mask[..., None]  # padding is zero (and masked out of every loss)
        progress = ((offset[:, None] + steps[None] + 1) / seg_len[:, None]) * mask
        batch: dict[str, Any] = {
            "actions": th.from_numpy(actions.astype(np.float32, copy=False)),
            "mask": th.from_numpy(mask),
            "progress": th.from_numpy(progress.astype(np.float32)),
            "skill": th.from_numpy(skill.copy()),
            "obs": self.gather_obs(traj, local_start, flat_start),
            # the recorded action just before the window (zero at a trajectory's start): step 0's fed-back action
            # for decoders with start_from_previous_action
            "prev_action": th.from_numpy(self.actions[np.maximum(flat_start - 1, 0)] * (local_start > 0)[:, None]),
        }
        if self.cond_dim:
            assert self.language is not None
            batch["cond"] = th.from_numpy(self.language[traj])
        if self.step_obs:
            local = local_start[:, None] + (gather - flat_start[:, None])
            rows = np.repeat(traj, len(steps))
            flat = self.gather_obs(rows, local.reshape(-1), gather.reshape(-1))
            shape = (len(idx), len(steps))
            if isinstance(flat, dict):
                batch["step_obs"] = {key: value.reshape(*shape, *value.shape[1:]) for key, value in flat.items()}
            else:
                batch["step_obs"] = flat.reshape(*shape, *flat.shape[1:])
        return batch


def batch_to(batch: dict[str, Any], device: th.device) -> dict[str, Any]:
    """Move a window batch (tensors, or dicts of tensors) to ``device``."""
    out: dict[str, Any] = {}
    for key, value in batch.items():
        if isinstance(value, dict):
            out[key] = {k: v.to(device, non_blocking=True) for k, v in value.items()}
        else:
            out[key] = value.to(device, non_blocking=True)
    return out
