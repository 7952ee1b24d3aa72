"""LIBERO benchmark tasks (LIBERO-90, -10, -Object, -Spatial, -Goal) as Gymnasium envs, when LIBERO is installed.

LIBERO 0.1.1 needs three things this project cannot ship, and :func:`check_libero_install` names each one missing:

* the ``libero`` package itself;
* robosuite **1.4** (LIBERO pins ``robosuite==1.4.0``; its envs call ``robosuite.load_controller_config`` and
  ``SingleArmEnv``, both gone in robosuite 1.5, which ``sb3-extract[robosuite]`` uses), so LIBERO runs in an
  environment of its own;
* its scene assets (meshes and textures, about 1 GB), which LIBERO downloads from the Hugging Face Hub on first use
  into ``libero/libero/assets`` (or the ``assets`` path of LIBERO's ``config.yaml``). Without network access they
  must be copied there by hand.

The task list and the instructions come from LIBERO's own task map (read as a plain file, so they are available as
soon as the package is installed). Observations follow :mod:`sb3_extract.envs.robosuite_env` (``"image"``,
``"state"``, ``"language"``); ``"state"`` is built from the robosuite observables under the names LIBERO's HDF5 files
use, so priors pretrained on the LIBERO datasets (loaded with ``obs_keys=LIBERO_STATE_KEYS``) accept it:

* ``ee_pos`` (3) = ``robot0_eef_pos``; ``ee_ori`` (3) = axis-angle of ``robot0_eef_quat``;
  ``ee_states`` (6) = both; ``gripper_states`` (2) = ``robot0_gripper_qpos``; ``joint_states`` (7) = ``robot0_joint_pos``.

Reward is sparse (1 on success, which terminates the episode); each reset starts from the next of the task's fixed
initial states, as LIBERO's evaluation does.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import re
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

LIBERO_SUITES: tuple[str, ...] = ("libero_spatial", "libero_object", "libero_goal", "libero_90", "libero_10")
#: LIBERO's low-dimensional ``obs`` keys, in the order the env concatenates them
LIBERO_STATE_KEYS: tuple[str, ...] = ("ee_pos", "ee_ori", "gripper_states", "joint_states")
LIBERO_IMAGE_KEY = "agentview_rgb"
#: episode step limits of LIBERO's evaluations (about 1.5x the longest demo of each suite)
LIBERO_MAX_STEPS: dict[str, int] = {
    "libero_spatial": 220,
    "libero_object": 280,
    "libero_goal": 300,
    "libero_10": 520,
    "libero_90": 400,
}
LIBERO_ENV_ID = "sb3_extract/Libero-v0"
LIBERO_INSTALL_HINT = (
    "LIBERO runs in its own Python environment: pip install libero==0.1.1 (it installs robosuite==1.4.0, "
    "which cannot share an environment with sb3-extract[robosuite]'s robosuite 1.5), then pip install sb3-extract"
)


@dataclass(frozen=True)
class LiberoTask:
    """One LIBERO task: its name (the BDDL file's stem), suite and language instruction."""

    name: str
    suite: str
    instruction: str

    @property
    def bddl_file(self) -> str:
        return f"{self.name}.bddl"

    @property
    def init_states_file(self) -> str:
        return f"{self.name}.pruned_init"


# ---------------------------------------------------------------------------------------------------------- install
def libero_package_dir() -> Path:
    """
    :return: the folder ``.../libero/libero`` of the installed package, found without importing it (LIBERO's
        ``__init__`` asks questions on stdin when it has no config file)
    :raises ImportError: if ``libero`` is not installed
    """
    spec = importlib.util.find_spec("libero")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(f"The LIBERO environments need the 'libero' package, which is not installed. {LIBERO_INSTALL_HINT}")
    return Path(list(spec.submodule_search_locations)[0]) / "libero"


def libero_config_file() -> Path:
    """LIBERO's ``config.yaml`` (``$LIBERO_CONFIG_PATH`` or ``~/.libero``), which may not exist yet."""
    return Path(os.environ.get("LIBERO_CONFIG_PATH", os.path.expanduser("~/.libero"))) / "config.yaml"


def libero_paths() -> dict[str, Path]:
    """
    The folders LIBERO reads: from its ``config.yaml`` when there is one, else the package defaults.

    :return: ``{"bddl_files", "init_states", "datasets", "assets"}`` -> path
    """
    root = libero_package_dir()
    paths = {
        "bddl_files": root / "bddl_files",
        "init_states": root / "init_files",
        "datasets": root.parent / "datasets",
        "assets": root / "assets",
    }
    config = libero_config_file()
    if config.is_file():
        import yaml

        with open(config) as file:
            data = yaml.safe_load(file) or {}
        for key in paths:
            if key in data:
                paths[key] = Path(data[key])
    return paths


def _instruction_from_name(name: str) -> str:
    # LIBERO-90 / -10 names start with a scene prefix, e.g. KITCHEN_SCENE3_turn_on_the_stove -> "turn on the stove"
    stem = re.sub(r"^[A-Z_]*SCENE\d+_", "", name)
    return " ".join(stem.split("_"))


def bddl_instruction(path: str | os.PathLike) -> str | None:
    """:return: the ``(:language ...)`` instruction of a BDDL file (what LIBERO's HDF5 ``problem_info`` holds), or ``None``."""
    match = re.search(r"\(:language\s+([^)]*)\)", Path(path).read_text())
    return None if match is None else " ".join(match.group(1).split())


def libero_tasks(suite: str) -> list[LiberoTask]:
    """
    The tasks of a LIBERO suite in LIBERO's default order, read from the package's task map.

    :param suite: one of :data:`LIBERO_SUITES`
    :raises ValueError: for an unknown suite
    :raises ImportError: if ``libero`` is not installed
    """
    if suite not in LIBERO_SUITES:
        raise ValueError(f"Unknown LIBERO suite {suite!r}; choose one of {list(LIBERO_SUITES)}")
    task_map_file = libero_package_dir() / "benchmark" / "libero_suite_task_map.py"
    if not task_map_file.is_file():
        raise FileNotFoundError(f"LIBERO's task map {task_map_file} is missing: reinstall libero. {LIBERO_INSTALL_HINT}")
    spec = importlib.util.spec_from_file_location("_sb3_extract_libero_task_map", task_map_file)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # a plain dict literal: imports nothing of LIBERO or robosuite
    return [LiberoTask(name, suite, _instruction_from_name(name)) for name in module.libero_task_map[suite]]


def check_libero_install(suite: str = "libero_10", task_id: int = 0) -> LiberoTask:
    """
    Check everything a LIBERO env needs and name all that is missing in one error.

    :return: the task
    :raises ImportError: if ``libero`` is missing or robosuite is not version 1.4
    :raises FileNotFoundError: if the scene assets, the task's BDDL file or its initial states are missing
    :raises ValueError: for an unknown suite or a task id out of range
    """
    tasks = libero_tasks(suite)  # ImportError without libero
    if not 0 <= task_id < len(tasks):
        raise ValueError(f"task_id {task_id} out of range: {suite} has tasks 0..{len(tasks) - 1}")
    task = tasks[task_id]
    try:
        robosuite_version = importlib.metadata.version("robosuite")
    except importlib.metadata.PackageNotFoundError:
        robosuite_version = None
    if robosuite_version is None or not robosuite_version.startswith("1.4"):
        found = "not installed" if robosuite_version is None else f"robosuite {robosuite_version} is installed"
        raise ImportError(f"LIBERO 0.1.1 needs robosuite 1.4.x ({found}). {LIBERO_INSTALL_HINT}")
    paths = libero_paths()
    missing = []
    assets = paths["assets"]
    if not assets.is_dir() or not any(assets.iterdir()):
        missing.append(
            f"the LIBERO scene assets folder {assets} (LIBERO downloads it from the Hugging Face Hub at first use, "
            "which needs network access: copy the 'assets' folder of a LIBERO checkout there, or point the 'assets' "
            f"entry of {libero_config_file()} at one)"
        )
    bddl = paths["bddl_files"] / suite / task.bddl_file
    if not bddl.is_file():
        missing.append(f"the task's BDDL file {bddl}")
    init = paths["init_states"] / suite / task.init_states_file
    if not init.is_file():
        missing.append(f"the task's initial states {init}")
    if missing:
        raise FileNotFoundError(
            f"Cannot build LIBERO task {suite}/{task_id} ({task.instruction!r}); missing: " + "; ".join(missing)
        )
    return task


def _ensure_libero_config() -> None:
    # LIBERO's __init__ calls input() when its config file is missing: write the package defaults first
    config = libero_config_file()
    if config.is_file():
        return
    import yaml

    root = libero_package_dir()
    config.parent.mkdir(parents=True, exist_ok=True)
    defaults = {
        "benchmark_root": str(root),
        "bddl_files": str(root / "bddl_files"),
        "init_states": str(root / "init_files"),
        "datasets": str(root.parent / "datasets"),
        "assets": str(root / "assets"),
    }
    tmp = config.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(defaults))
    os.replace(tmp, config)


# ---------------------------------------------------------------------------------------------------------- state
def quat_to_axis_angle(quat_xyzw: np.ndarray) -> np.ndarray:
    """Axis-angle (rotation vector) of an ``(x, y, z, w)`` quaternion, angle in ``[0, pi]`` (as robosuite's)."""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    q = q / max(float(np.linalg.norm(q)), 1e-12)
    if q[3] < 0:  # the same rotation with w >= 0 has its angle in [0, pi]
        q = -q
    sin_half = np.linalg.norm(q[:3])
    if sin_half < 1e-12:
        return np.zeros(3)
    angle = 2.0 * np.arctan2(sin_half, q[3])
    return q[:3] / sin_half * angle


def libero_state(raw: dict[str, Any], keys: Sequence[str] = LIBERO_STATE_KEYS) -> np.ndarray:
    """
    LIBERO's low-dimensional observation from robosuite observables (see the module docstring).

    :param raw: robosuite observation dict
    :param keys: LIBERO ``obs`` key names, in the order to concatenate
    :return: float32 vector
    """
    parts = {
        "ee_pos": lambda: np.asarray(raw["robot0_eef_pos"]),
        "ee_ori": lambda: quat_to_axis_angle(raw["robot0_eef_quat"]),
        "ee_states": lambda: np.concatenate([raw["robot0_eef_pos"], quat_to_axis_angle(raw["robot0_eef_quat"])]),
        "gripper_states": lambda: np.asarray(raw["robot0_gripper_qpos"]),
        "joint_states": lambda: np.asarray(raw["robot0_joint_pos"]),
    }
    unknown = [k for k in keys if k not in parts]
    if unknown:
        raise ValueError(f"Unknown LIBERO state keys {unknown}; known: {sorted(parts)}")
    return np.concatenate([np.asarray(parts[k](), dtype=np.float32).ravel() for k in keys])


# ---------------------------------------------------------------------------------------------------------- env
class LiberoEnv(gym.Env):
    """
    One LIBERO task as a Gymnasium env (needs LIBERO, robosuite 1.4 and the scene assets: see the module docstring).

    :param suite: LIBERO suite (``libero_90``, ``libero_10``, ``libero_object``, ``libero_spatial``, ``libero_goal``)
    :param task_id: index of the task in the suite
    :param obs_keys: which of ``"image"``, ``"state"``, ``"language"`` to observe
    :param image_size: camera frame size (LIBERO's datasets use 128; EXTRACT's policies 84)
    :param frame_stack: frames stacked on the channel axis
    :param state_keys: LIBERO low-dimensional keys forming ``"state"``
    :param language_embedding: the instruction's embedding, to skip loading the sentence model
    :param language_model: sentence-transformers model (``None``: bundled all-MiniLM-L6-v2)
    :param max_episode_steps: truncate after this many steps (``"auto"``: :data:`LIBERO_MAX_STEPS` of the suite,
        ``None``: never)
    :param settle_steps: no-op steps after each reset so that objects come to rest (not counted as env steps)
    :param init_state_id: start every episode from this initial state (``None``: cycle through all of them)
    :raises ImportError: / :raises FileNotFoundError: naming what is missing (see :func:`check_libero_install`)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        suite: str = "libero_10",
        task_id: int = 0,
        obs_keys: Sequence[str] = ("image", "state", "language"),
        image_size: int = 84,
        frame_stack: int = 2,
        state_keys: Sequence[str] = LIBERO_STATE_KEYS,
        language_embedding: np.ndarray | Sequence[float] | None = None,
        language_model: str | None = None,
        max_episode_steps: int | str | None = "auto",
        settle_steps: int = 5,
        init_state_id: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        self.obs_keys = (obs_keys,) if isinstance(obs_keys, str) else tuple(obs_keys)
        bad = sorted(set(self.obs_keys) - {"image", "state", "language"})
        if bad or not self.obs_keys:
            raise ValueError(f"obs_keys must be names among ['image', 'state', 'language'], got {list(self.obs_keys)}")
        self.task = check_libero_install(suite, task_id)
        bddl_file = libero_paths()["bddl_files"] / suite / self.task.bddl_file
        # the BDDL's own wording is what the demos' problem_info (and so the pretrained embeddings) used
        self.instruction = bddl_instruction(bddl_file) or self.task.instruction
        self.suite, self.task_id = suite, task_id
        self.image_size, self.frame_stack = int(image_size), int(frame_stack)
        self.state_keys = tuple(state_keys)
        if max_episode_steps == "auto":
            max_episode_steps = LIBERO_MAX_STEPS[suite]
        elif max_episode_steps is not None and (isinstance(max_episode_steps, str) or int(max_episode_steps) < 1):
            raise ValueError(f"max_episode_steps must be 'auto', a positive int or None, got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.settle_steps = int(settle_steps)
        self.render_mode = render_mode

        _ensure_libero_config()
        import torch as th
        from libero.libero.envs import OffScreenRenderEnv

        paths = libero_paths()
        self._env = OffScreenRenderEnv(
            bddl_file_name=str(paths["bddl_files"] / suite / self.task.bddl_file),
            camera_heights=self.image_size,
            camera_widths=self.image_size,
        )
        # LIBERO stores the initial states as a pickled numpy array inside the package (trusted, not a model file)
        init_path = paths["init_states"] / suite / self.task.init_states_file
        self.init_states = np.asarray(th.load(init_path, weights_only=False))
        if init_state_id is not None and not 0 <= init_state_id < len(self.init_states):
            raise ValueError(f"init_state_id must be in [0, {len(self.init_states)}), got {init_state_id}")
        self.init_state_id = init_state_id
        self._episode = 0

        self.language_embedding: np.ndarray | None = None
        if "language" in self.obs_keys:
            if language_embedding is not None:
                self.language_embedding = np.asarray(language_embedding, dtype=np.float32)
            else:
                from sb3_extract.language import default_embedder

                self.language_embedding = default_embedder(language_model).embed_one(self.instruction)
        subspaces: dict[str, spaces.Space] = {}
        if "state" in self.obs_keys:
            dim = libero_state(self._env.reset(), self.state_keys).shape[0]
            subspaces["state"] = spaces.Box(-np.inf, np.inf, (dim,), dtype=np.float32)
        if "image" in self.obs_keys:
            subspaces["image"] = spaces.Box(0, 255, (3 * self.frame_stack, self.image_size, self.image_size), dtype=np.uint8)
        if "language" in self.obs_keys:
            assert self.language_embedding is not None
            subspaces["language"] = spaces.Box(-np.inf, np.inf, self.language_embedding.shape, dtype=np.float32)
        self.observation_space = (
            next(iter(subspaces.values()))
            if len(subspaces) == 1
            else spaces.Dict({k: subspaces[k] for k in sorted(subspaces)})
        )
        self.action_space = spaces.Box(-1.0, 1.0, (7,), dtype=np.float32)
        self._frames: deque[np.ndarray] = deque(maxlen=self.frame_stack)
        self._raw: dict[str, Any] = {}
        self._steps = 0

    def _observation(self) -> Any:
        out: dict[str, np.ndarray] = {}
        if "state" in self.obs_keys:
            out["state"] = libero_state(self._raw, self.state_keys)
        if "image" in self.obs_keys:
            out["image"] = np.concatenate(list(self._frames), axis=0)
        if "language" in self.obs_keys:
            assert self.language_embedding is not None
            out["language"] = self.language_embedding.copy()
        return next(iter(out.values())) if len(out) == 1 else {k: out[k] for k in sorted(out)}

    def _push_frame(self, fill: bool = False) -> None:
        if "image" not in self.obs_keys:
            return
        frame = np.ascontiguousarray(np.asarray(self._raw["agentview_image"])[::-1].transpose(2, 0, 1), dtype=np.uint8)
        if fill:
            self._frames.clear()
            self._frames.extend([frame] * self.frame_stack)
        else:
            self._frames.append(frame)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._env.seed(seed)
        self._env.reset()
        index = self.init_state_id if self.init_state_id is not None else self._episode % len(self.init_states)
        self._episode += 1
        self._raw = dict(self._env.set_init_state(self.init_states[index]))
        settle = np.zeros(7)
        settle[-1] = -1.0  # gripper open
        for _ in range(self.settle_steps):
            self._raw = dict(self._env.step(settle)[0])
        self._steps = 0
        self._push_frame(fill=True)
        return self._observation(), {"is_success": bool(self._env.check_success()), "init_state_id": index}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if action.shape != (7,):
            raise ValueError(f"LIBERO actions have shape (7,), got {action.shape}")
        raw, _, _, _ = self._env.step(action)
        self._raw = dict(raw)
        self._steps += 1
        self._push_frame()
        success = bool(self._env.check_success())
        truncated = self.max_episode_steps is not None and self._steps >= self.max_episode_steps and not success
        return self._observation(), float(success), success, truncated, {"is_success": success}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or not self._raw:
            return None
        return np.asarray(self._raw["agentview_image"])[::-1].copy()

    def close(self) -> None:
        self._env.close()


def register_libero_envs() -> None:
    """Register ``sb3_extract/Libero-v0`` (``gym.make(LIBERO_ENV_ID, suite="libero_10", task_id=3)``); LIBERO is
    imported only when the env is made."""
    if LIBERO_ENV_ID not in gym.registry:
        gym.register(id=LIBERO_ENV_ID, entry_point="sb3_extract.envs.libero_env:LiberoEnv")


__all__ = [
    "LIBERO_ENV_ID",
    "LIBERO_IMAGE_KEY",
    "LIBERO_MAX_STEPS",
    "LIBERO_STATE_KEYS",
    "LIBERO_SUITES",
    "LiberoEnv",
    "LiberoTask",
    "check_libero_install",
    "bddl_instruction",
    "libero_package_dir",
    "libero_paths",
    "libero_state",
    "libero_tasks",
    "quat_to_axis_angle",
    "register_libero_envs",
]
