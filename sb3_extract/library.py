"""``SkillLibrary``: the saved artifact of a pretrained skill set.

On disk a library is a folder that loads without executing code::

    library.json        metadata: format version, model config, action space, skill execution settings,
                        embedder, statistics, SHA-256 of the other files
    model.safetensors   weights of encoder, decoder and priors
    clustering.npz      optional: the fitted clustering model (centres + config), loaded with allow_pickle=False

Loading checks the format version, the checksums (a truncated or corrupt file is caught) and that every tensor
has the shape the metadata implies, and raises a ``ValueError`` naming the problem.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from stable_baselines3.common.utils import get_device

from sb3_extract.atomic import atomic_folder
from sb3_extract.skill_model import DecoderState, SkillModel, SkillModelConfig

FORMAT_NAME = "sb3-extract-skill-library"
FORMAT_VERSION = 1
METADATA_FILE = "library.json"
WEIGHTS_FILE = "model.safetensors"
CLUSTERING_FILE = "clustering.npz"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class SkillLibrary:
    """A pretrained skill set: decoder ``p(a, l | z, d)``, priors ``p_d(d|s)``, ``p_z(z|s,d)``, encoder ``q(z|a,d)``.

    :param model: the trained skill model
    :param action_low: lower bound of the low-level action space the skills were trained on
    :param action_high: upper bound of that action space
    :param progress_threshold: a skill stops once its predicted progress reaches this value
    :param max_skill_len: a skill stops after this many low-level steps (at most ``model.config.max_len``)
    :param z_max: skill arguments live in ``[-z_max, z_max]`` (the policy squashes them there); must equal the model's
        ``arg_bound`` when it has one (the decoder was trained on arguments squashed to that bound)
    :param embedder: description of the embedder used for skill extraction (JSON-able)
    :param env_id: id of the environment the data came from, if known
    :param clustering: arrays of the fitted clustering model (see ``sb3_extract.offline.cluster``)
    :param stats: JSON-able statistics of the extraction and training (segments per skill, lengths, losses)
    """

    def __init__(
        self,
        model: SkillModel,
        action_low: np.ndarray | list[float],
        action_high: np.ndarray | list[float],
        progress_threshold: float = 1.0,
        max_skill_len: int | None = None,
        z_max: float = 2.0,
        embedder: dict[str, Any] | None = None,
        env_id: str | None = None,
        clustering: dict[str, np.ndarray] | None = None,
        stats: dict[str, Any] | None = None,
    ) -> None:
        self.model = model
        self.config: SkillModelConfig = model.config
        self.action_low = np.asarray(action_low, dtype=np.float32).reshape(-1)
        self.action_high = np.asarray(action_high, dtype=np.float32).reshape(-1)
        if self.action_low.shape != (self.config.action_dim,) or self.action_high.shape != (self.config.action_dim,):
            raise ValueError(
                f"action bounds must have shape ({self.config.action_dim},) to match the model, "
                f"got {self.action_low.shape} and {self.action_high.shape}"
            )
        self.max_skill_len = int(max_skill_len or self.config.max_len)
        if not 1 <= self.max_skill_len <= self.config.max_len:
            raise ValueError(f"max_skill_len must be in [1, {self.config.max_len}], got {self.max_skill_len}")
        self.progress_threshold = float(progress_threshold)
        self.z_max = float(z_max)
        if self.config.arg_bound is not None and not np.isclose(self.z_max, self.config.arg_bound):
            raise ValueError(
                f"z_max={self.z_max} differs from the model's arg_bound={self.config.arg_bound}: the decoder was trained "
                "on arguments squashed to [-arg_bound, arg_bound], and the RL policy squashes to [-z_max, z_max]"
            )
        self.embedder = dict(embedder or {})
        self.env_id = env_id
        self.clustering = clustering
        self.stats = dict(stats or {})
        self.path: str | None = None
        self.model.eval()
        for param in self.model.parameters():
            param.requires_grad_(False)

    # ------------------------------------------------------------------ properties
    @property
    def n_skills(self) -> int:
        return self.config.n_skills

    @property
    def z_dim(self) -> int:
        return self.config.z_dim

    @property
    def obs_spec(self) -> dict[str, Any]:
        return self.config.obs_spec

    @property
    def device(self) -> th.device:
        return next(self.model.parameters()).device

    @property
    def action_space(self) -> spaces.Box:
        return spaces.Box(self.action_low, self.action_high, dtype=np.float32)

    def metadata(self) -> dict[str, Any]:
        """Everything but the weights, as JSON-able data."""
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "model_config": self.config.to_dict(),
            "action_space": {"low": self.action_low.tolist(), "high": self.action_high.tolist()},
            "progress_threshold": self.progress_threshold,
            "max_skill_len": self.max_skill_len,
            "z_max": self.z_max,
            "embedder": self.embedder,
            "env_id": self.env_id,
            "stats": self.stats,
        }

    # ------------------------------------------------------------------ skill execution
    @th.no_grad()
    def decode(
        self, skill: np.ndarray | int, z: np.ndarray, cond: np.ndarray | None = None, prev_action: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Decode skills open loop in one batched call (open-loop decoders; closed-loop ones raise ``ValueError``).

        :param skill: (B,) or scalar skill ids
        :param z: (B, z_dim) or (z_dim,) arguments
        :param cond: optional (B, cond_dim) conditioning vectors
        :param prev_action: optional (B, action_dim) actions executed just before the skills; read only by libraries
            trained with ``start_from_previous_action`` (:attr:`uses_previous_action`; zero when not given)
        :return: actions (B, max_skill_len, action_dim) and predicted progress (B, max_skill_len)
        """
        skill_t = th.as_tensor(np.atleast_1d(skill), dtype=th.long, device=self.device)
        z_t = th.as_tensor(np.atleast_2d(z), dtype=th.float32, device=self.device)
        cond_t = None if cond is None else th.as_tensor(np.atleast_2d(cond), dtype=th.float32, device=self.device)
        actions, progress = self.model.decode(z_t, skill_t, cond_t, self._prev_action(prev_action))
        steps = self.max_skill_len
        return actions[:, :steps].cpu().numpy(), progress[:, :steps].cpu().numpy()

    @property
    def closed_loop(self) -> bool:
        """Whether the decoder sees the state at every step (then skills run with :meth:`begin` / :meth:`advance`)."""
        return self.config.decoder == "closed_loop"

    @property
    def uses_previous_action(self) -> bool:
        """Whether a skill's first action depends on the action executed before it (``start_from_previous_action``)."""
        return bool(self.config.start_from_previous_action)

    def _prev_action(self, prev_action: np.ndarray | None) -> th.Tensor | None:
        if prev_action is None or not self.uses_previous_action:
            return None
        return th.as_tensor(np.atleast_2d(prev_action), dtype=th.float32, device=self.device)

    def begin(
        self, skill: np.ndarray | int, z: np.ndarray, cond: np.ndarray | None = None, prev_action: np.ndarray | None = None
    ) -> DecoderState:
        """Start executing skills one step at a time (any decoder; needed for closed-loop ones).

        :param skill: (B,) or scalar skill ids
        :param z: (B, z_dim) or (z_dim,) arguments
        :param cond: optional (B, cond_dim) conditioning vectors
        :param prev_action: optional (B, action_dim), as in :meth:`decode`
        :return: the decoder state to pass to :meth:`advance`
        """
        skill_t = th.as_tensor(np.atleast_1d(skill), dtype=th.long, device=self.device)
        z_t = th.as_tensor(np.atleast_2d(z), dtype=th.float32, device=self.device)
        cond_t = None if cond is None else th.as_tensor(np.atleast_2d(cond), dtype=th.float32, device=self.device)
        return self.model.decoder.begin(z_t, skill_t, cond_t, self._prev_action(prev_action))

    def advance(self, state: DecoderState, obs: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """The next action (B, action_dim) and predicted progress (B,) of skills started with :meth:`begin`.

        :param obs: closed loop: the current observations, (B, ...) arrays or a dict of those (as the env gives them
            with a leading batch axis)
        """
        obs_t: Any = None
        if obs is not None:
            if isinstance(obs, dict):
                obs_t = {key: th.as_tensor(np.asarray(value), device=self.device) for key, value in obs.items()}
            else:
                obs_t = th.as_tensor(np.asarray(obs), device=self.device)
        action, progress = self.model.decoder.advance(state, obs_t)
        return action.cpu().numpy(), progress.cpu().numpy()

    def skill_length(self, progress: np.ndarray, threshold: float | None = None, max_len: int | None = None) -> int:
        """Number of steps to execute for one decoded skill: up to the first step whose progress >= threshold.

        :param threshold: override of ``progress_threshold``
        :param max_len: override of ``max_skill_len``
        """
        max_len = self.max_skill_len if max_len is None else max_len
        if not self.config.use_progress:
            return max_len
        threshold = self.progress_threshold if threshold is None else threshold
        done = np.flatnonzero(progress[:max_len] >= threshold)
        return int(done[0]) + 1 if done.size else max_len

    def to(self, device: th.device | str) -> SkillLibrary:
        self.model.to(get_device(device))
        return self

    # ------------------------------------------------------------------ save / load
    def save(self, path: str | os.PathLike) -> Path:
        """Write the library folder atomically (a temporary folder renamed into place) and return its path."""
        target = Path(path)
        with atomic_folder(target) as tmp:
            state = {key: value.detach().cpu().contiguous() for key, value in self.model.state_dict().items()}
            save_file(state, str(tmp / WEIGHTS_FILE))
            meta = self.metadata()
            meta["files"] = {WEIGHTS_FILE: _sha256(tmp / WEIGHTS_FILE)}
            if self.clustering is not None:
                arrays = {key: np.asarray(value) for key, value in self.clustering.items()}
                if any(value.dtype == object for value in arrays.values()):
                    raise ValueError("clustering arrays must be numeric or string arrays, not Python objects")
                with open(tmp / CLUSTERING_FILE, "wb") as handle:
                    np.savez(handle, **arrays)  # type: ignore[arg-type]
                meta["files"][CLUSTERING_FILE] = _sha256(tmp / CLUSTERING_FILE)
            (tmp / METADATA_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
        self.path = str(target)
        return target

    @classmethod
    def load(cls, path: str | os.PathLike, device: th.device | str = "auto") -> SkillLibrary:
        """Load a library folder written by :meth:`save`; raises ``ValueError`` on any inconsistency."""
        folder = Path(path)
        if not folder.exists():
            raise FileNotFoundError(
                f"No skill library at {folder}. Create one with `sb3-extract pretrain` (or `sb3-extract demo`)."
            )
        if not folder.is_dir() or not (folder / METADATA_FILE).is_file():
            raise ValueError(f"{folder} is not a skill library folder: it has no {METADATA_FILE}")
        try:
            meta = json.loads((folder / METADATA_FILE).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ValueError(f"Corrupt skill library metadata {folder / METADATA_FILE}: {error}") from error
        if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
            raise ValueError(f"{folder / METADATA_FILE} is not sb3-extract skill library metadata")
        version = meta.get("format_version")
        if not isinstance(version, int) or version > FORMAT_VERSION:
            raise ValueError(
                f"Skill library {folder} has format version {version}; this sb3-extract reads versions <= "
                f"{FORMAT_VERSION}. Upgrade sb3-extract to load it."
            )
        files = meta.get("files", {})
        if WEIGHTS_FILE not in files:
            raise ValueError(f"Skill library metadata {folder / METADATA_FILE} lists no weights file")
        for name, expected in files.items():
            file = folder / name
            if not file.is_file():
                raise ValueError(f"Skill library {folder} is missing {name}")
            if _sha256(file) != expected:
                raise ValueError(f"Skill library file {file} is corrupt or truncated (checksum mismatch)")
        try:
            config = SkillModelConfig.from_dict(meta["model_config"])
            model = SkillModel(config)
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"Invalid model config in {folder / METADATA_FILE}: {error}") from error
        try:
            state = load_file(str(folder / WEIGHTS_FILE))
        except (SafetensorError, OSError) as error:
            raise ValueError(f"Cannot read weights {folder / WEIGHTS_FILE}: {error}") from error
        expected_shapes = {key: tuple(value.shape) for key, value in model.state_dict().items()}
        actual_shapes = {key: tuple(value.shape) for key, value in state.items()}
        if expected_shapes != actual_shapes:
            missing = sorted(set(expected_shapes) - set(actual_shapes))
            extra = sorted(set(actual_shapes) - set(expected_shapes))
            wrong = sorted(k for k in set(expected_shapes) & set(actual_shapes) if expected_shapes[k] != actual_shapes[k])
            raise ValueError(
                f"Weights in {folder / WEIGHTS_FILE} disagree with the metadata: missing {missing[:5]}, "
                f"unexpected {extra[:5]}, wrong shape {[(k, actual_shapes[k], expected_shapes[k]) for k in wrong[:5]]}"
            )
        model.load_state_dict(state)
        clustering = None
        if CLUSTERING_FILE in files:
            try:
                with np.load(folder / CLUSTERING_FILE, allow_pickle=False) as data:
                    clustering = {key: data[key] for key in data.files}
            except (ValueError, OSError, zipfile.BadZipFile) as error:
                raise ValueError(f"Cannot read clustering model {folder / CLUSTERING_FILE}: {error}") from error
        action = meta.get("action_space", {})
        library = cls(
            model=model,
            action_low=action.get("low", []),
            action_high=action.get("high", []),
            progress_threshold=meta.get("progress_threshold", 0.9),
            max_skill_len=meta.get("max_skill_len"),
            z_max=meta.get("z_max", 2.0),
            embedder=meta.get("embedder"),
            env_id=meta.get("env_id"),
            clustering=clustering,
            stats=meta.get("stats"),
        )
        library.to(device)
        library.path = str(folder)
        return library

    def __repr__(self) -> str:
        return (
            f"SkillLibrary(n_skills={self.n_skills}, z_dim={self.z_dim}, action_dim={self.config.action_dim}, "
            f"obs_spec={self.obs_spec}, max_skill_len={self.max_skill_len}, path={self.path!r})"
        )
