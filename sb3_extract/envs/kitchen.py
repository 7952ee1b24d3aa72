"""Franka Kitchen target tasks: subtasks completed in a fixed order (EXTRACT's kitchen benchmark).

The simulator is gymnasium-robotics' ``FrankaKitchen-v1`` model (MuJoCo 3). The subtask joints and goals are read from
``gymnasium_robotics`` itself (``OBS_ELEMENT_INDICES`` / ``OBS_ELEMENT_GOALS``), not from its docs, which differ
(the microwave goal is -0.75 in the code, 0.37 in the docs).

Reward of the ordered task with subtasks ``(k_1, ..., k_n)`` and ``c_t`` of them done in order after step ``t``:

.. math::

    c_t = \\max \\{ j \\le n : \\| q_{k_i} - g_{k_i} \\| < 0.3 \\text{ held at some step} \\ge t_{i-1},\\ i \\le j \\},
    \\qquad r_t = c_t - c_{t-1}

so the return is at most ``n`` (4 for the paper's microwave -> kettle -> bottom burner -> light switch) and the episode
terminates once ``c_t = n``. A subtask done out of order earns nothing by itself, but if it still holds when its turn
comes, it counts then (as in SPiRL's ordered kitchen).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering unless the user chose a backend (read at mujoco import)

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_extract._notices import silence_if_requested

silence_if_requested()  # sb3-extract's commands drop gymnasium-robotics' Adroit reward notice (printed at its import)

try:  # the kitchen extra: gymnasium-robotics + mujoco
    import mujoco
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
        BONUS_THRESH,
        OBS_ELEMENT_GOALS,
        OBS_ELEMENT_INDICES,
        KitchenEnv,
    )

    from sb3_extract.envs.pixels import KitchenPixelObservation, KitchenRenderer
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "The kitchen environments need the 'kitchen' extra: pip install 'sb3-extract[kitchen]' "
        "(gymnasium-robotics, mujoco<=3.9.0)"
    ) from exc

KITCHEN_TARGET_ENV_ID = "sb3_extract/KitchenMKBL-v0"

#: the paper's target task, in order
TARGET_TASKS: tuple[str, ...] = ("microwave", "kettle", "bottom burner", "light switch")
#: every subtask the kitchen model defines, in gymnasium-robotics' order
ALL_SUBTASKS: tuple[str, ...] = tuple(OBS_ELEMENT_GOALS.keys())
#: qpos indices of each subtask's joints and their goal values (copied so callers cannot mutate the library's)
SUBTASK_INDICES: dict[str, np.ndarray] = {k: np.array(v, dtype=np.int64) for k, v in OBS_ELEMENT_INDICES.items()}
SUBTASK_GOALS: dict[str, np.ndarray] = {k: np.array(v, dtype=np.float64) for k, v in OBS_ELEMENT_GOALS.items()}
#: a subtask is complete when its joints are within this Euclidean distance of the goal
COMPLETION_THRESHOLD: float = float(BONUS_THRESH)
#: pairs (a, b) that cannot be done with a before b: the open right hinge door blocks the slide cabinet's handle
BLOCKED_ORDERS: tuple[tuple[str, str], ...] = (("hinge cabinet", "slide cabinet"),)

OBS_DIM = 59
ACTION_DIM = 9
#: number of floats of ``mujoco.mj_getState(..., mjSTATE_INTEGRATION)`` for the kitchen model
SIM_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def validate_tasks(tasks: Sequence[str]) -> tuple[str, ...]:
    """
    Check an ordered list of kitchen subtasks.

    :param tasks: subtask names, in the order they must be done
    :return: the names as a tuple
    :raises ValueError: for an empty list, an unknown name, a repeated name or an order that the kitchen
        makes impossible (see ``BLOCKED_ORDERS``)
    """
    if isinstance(tasks, str):
        raise ValueError(f"tasks must be a sequence of subtask names, not the string {tasks!r}; e.g. ({tasks!r},)")
    tasks = tuple(tasks)
    if len(tasks) == 0:
        raise ValueError(f"tasks is empty: name at least one subtask of {list(ALL_SUBTASKS)}")
    unknown = [t for t in tasks if t not in SUBTASK_GOALS]
    if unknown:
        raise ValueError(f"Unknown kitchen subtask(s) {unknown}; valid names are {list(ALL_SUBTASKS)}")
    if len(set(tasks)) != len(tasks):
        raise ValueError(f"Subtask order {list(tasks)} repeats a subtask: each subtask can be completed once")
    for first, second in BLOCKED_ORDERS:
        if first in tasks and second in tasks and tasks.index(first) < tasks.index(second):
            raise ValueError(
                f"Impossible subtask order {list(tasks)}: {first!r} before {second!r} cannot be done "
                f"(the open door blocks the handle); put {second!r} first"
            )
    return tasks


def subtask_distance(qpos: np.ndarray, task: str) -> float:
    """
    Distance of a subtask's joints from its goal, ``|| q[idx_k] - g_k ||_2``.

    :param qpos: the simulator's ``qpos`` (30 floats)
    :param task: subtask name
    :return: the distance (complete below ``COMPLETION_THRESHOLD``)
    """
    return float(np.linalg.norm(qpos[SUBTASK_INDICES[task]] - SUBTASK_GOALS[task]))


def subtask_done(qpos: np.ndarray, task: str) -> bool:
    """:return: whether ``task`` is complete in the configuration ``qpos``."""
    return subtask_distance(qpos, task) < COMPLETION_THRESHOLD


#: offset from an object joint's ``qpos`` index to its column of the 59-d observation, whose object positions (``qpos``
#: 9..29) follow the robot's 9 joint positions and 9 joint velocities
_OBJECT_OBS_OFFSET = 9


def subtask_object_columns(tasks: Sequence[str] = ALL_SUBTASKS) -> tuple[list[int], list[list[int]]]:
    """The observation's columns of the subtasks' objects, and those columns grouped per subtask.

    For an extraction that clusters which object moves (:mod:`sb3_extract.offline.motion`)::

        columns, groups = subtask_object_columns()
        embedder = make_embedder("state", indices=columns)
        config = ClusterConfig(n_skills=7, diff="motion", motion_groups=groups)

    :param tasks: the subtasks whose objects to take, in the groups' order
    :return: ``(columns, groups)``: observation columns, and per subtask the positions of its columns in ``columns``
    """
    columns: list[int] = []
    groups: list[list[int]] = []
    unknown = [t for t in tasks if t not in SUBTASK_INDICES]
    if isinstance(tasks, str) or unknown or len(set(tasks)) != len(tasks):
        raise ValueError(f"tasks must be distinct subtask names of {list(ALL_SUBTASKS)}, got {tasks!r}")
    for task in tasks:
        joints = (SUBTASK_INDICES[task] + _OBJECT_OBS_OFFSET).tolist()
        groups.append(list(range(len(columns), len(columns) + len(joints))))
        columns.extend(joints)
    return columns, groups


def get_sim_state(model: Any, data: Any) -> np.ndarray:
    """
    The full integration state (time, qpos, qvel, act, warm start, ...) of a MuJoCo simulation.

    :param model: ``mujoco.MjModel``
    :param data: ``mujoco.MjData``
    :return: float64 vector (396 floats for the kitchen)
    """
    state = np.empty(mujoco.mj_stateSize(model, SIM_STATE_SPEC), dtype=np.float64)
    mujoco.mj_getState(model, data, state, SIM_STATE_SPEC)
    return state


def set_sim_state(model: Any, data: Any, state: np.ndarray) -> None:
    """
    Restore a state saved by :func:`get_sim_state` and recompute positions (``mj_forward``), so that sites and
    rendering match it exactly.

    :param model: ``mujoco.MjModel``
    :param data: ``mujoco.MjData``
    :param state: vector from :func:`get_sim_state`
    :raises ValueError: if the vector has the wrong size for this model
    """
    state = np.asarray(state, dtype=np.float64)
    expected = mujoco.mj_stateSize(model, SIM_STATE_SPEC)
    if state.shape != (expected,):
        raise ValueError(f"Simulator state has shape {state.shape}, expected ({expected},) (mjSTATE_INTEGRATION)")
    mujoco.mj_setState(model, data, state, SIM_STATE_SPEC)
    mujoco.mj_forward(model, data)


class KitchenTaskEnv(gym.Env):
    """
    Franka Kitchen with an ordered list of subtasks: +1 per subtask completed in order (see the module docstring).

    :param tasks: subtasks in the order they must be completed (default: the paper's microwave, kettle,
        bottom burner, light switch)
    :param max_episode_steps: truncate after this many steps (``None``: never, leave it to a ``TimeLimit``)
    :param obs_type: ``"state"`` for the 59-d ``Box`` observation, ``"dict"`` for
        ``{"observation": 59-d, "achieved_goal": ..., "desired_goal": ...}`` with the goals of ``tasks`` concatenated
    :param robot_noise_ratio: observation noise on the robot joints (gymnasium-robotics' default 0.01)
    :param object_noise_ratio: observation noise on the objects (gymnasium-robotics' default 0.0005)
    :param render_mode: ``None`` or ``"rgb_array"`` (the model's own renderer; use
        :class:`sb3_extract.envs.pixels.KitchenPixelObservation` for cheap learning frames)
    :param width: width of ``render()`` frames
    :param height: height of ``render()`` frames
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 12}

    def __init__(
        self,
        tasks: Sequence[str] = TARGET_TASKS,
        max_episode_steps: int | None = 280,
        obs_type: str = "state",
        robot_noise_ratio: float = 0.01,
        object_noise_ratio: float = 0.0005,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        super().__init__()
        self.tasks = validate_tasks(tasks)
        if obs_type not in ("state", "dict"):
            raise ValueError(f"obs_type must be 'state' or 'dict', got {obs_type!r}")
        if max_episode_steps is not None and int(max_episode_steps) <= 0:
            raise ValueError(f"max_episode_steps must be positive or None, got {max_episode_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.obs_type = obs_type
        self.render_mode = render_mode
        # all subtasks tracked, none removed and no early termination: this class owns reward and termination
        self.kitchen = KitchenEnv(
            tasks_to_complete=list(ALL_SUBTASKS),
            terminate_on_tasks_completed=False,
            remove_task_when_completed=False,
            object_noise_ratio=object_noise_ratio,
            robot_noise_ratio=robot_noise_ratio,
            render_mode=render_mode,
            width=width,
            height=height,
        )
        self.model = self.kitchen.model
        self.data = self.kitchen.data
        self.dt = float(self.kitchen.robot_env.dt)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float64)
        state_space = spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)
        if obs_type == "state":
            self.observation_space: spaces.Space = state_space
        else:
            goal_dim = int(sum(len(SUBTASK_INDICES[t]) for t in self.tasks))
            goal_space = spaces.Box(-np.inf, np.inf, shape=(goal_dim,), dtype=np.float64)
            self.observation_space = spaces.Dict(
                {"observation": state_space, "achieved_goal": goal_space, "desired_goal": goal_space}
            )
        self._desired_goal = np.concatenate([SUBTASK_GOALS[t] for t in self.tasks])
        self._n_done = 0
        self._steps = 0
        self._last_state_obs = np.zeros(OBS_DIM)

    # ------------------------------------------------------------------ observations
    def _format_obs(self, state_obs: np.ndarray) -> Any:
        if self.obs_type == "state":
            return state_obs.copy()
        achieved = np.concatenate([self.data.qpos[SUBTASK_INDICES[t]] for t in self.tasks])
        return {"observation": state_obs.copy(), "achieved_goal": achieved.copy(), "desired_goal": self._desired_goal.copy()}

    def observe(self) -> Any:
        """
        Re-read the observation from the simulator (after :meth:`set_sim_state` or a start perturbation).

        The robot's joint reading is also what the next action is added to (gymnasium-robotics computes the position
        target as ``q_obs + 2 * a * dt``), so it is refreshed too.
        """
        robot_obs = self.kitchen.robot_env._get_obs()
        state_obs = self.kitchen._get_obs(robot_obs)["observation"]
        self._last_state_obs = np.asarray(state_obs, dtype=np.float64)
        return self._format_obs(self._last_state_obs)

    def _info(self, step_done: Sequence[str]) -> dict[str, Any]:
        return {
            "tasks_completed": self._n_done,
            "is_success": self._n_done == len(self.tasks),
            "step_task_completions": list(step_done),
            "tasks_to_complete": list(self.tasks[self._n_done :]),
        }

    def _advance(self) -> list[str]:
        # the next subtasks in order that hold now; several can count in one step
        newly = []
        while self._n_done < len(self.tasks) and subtask_done(self.data.qpos, self.tasks[self._n_done]):
            newly.append(self.tasks[self._n_done])
            self._n_done += 1
        return newly

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """
        Reset to the kitchen's fixed start (gymnasium-robotics does not randomise it; only the observation noise is
        seeded). ``options={"sim_state": vector}`` starts from a saved simulator state instead.
        """
        super().reset(seed=seed)
        self.kitchen.reset(seed=seed)
        if options is not None and "sim_state" in options:
            set_sim_state(self.model, self.data, options["sim_state"])
        self._n_done = 0
        self._steps = 0
        obs = self.observe()
        self._advance()
        return obs, self._info([])

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (ACTION_DIM,):
            raise ValueError(f"Kitchen actions have shape ({ACTION_DIM},), got {action.shape}")
        obs_dict, _, _, _, _ = self.kitchen.step(action)
        self._last_state_obs = np.asarray(obs_dict["observation"], dtype=np.float64)
        self._steps += 1
        before = self._n_done
        newly = self._advance()
        reward = float(self._n_done - before)
        terminated = self._n_done == len(self.tasks)
        truncated = self.max_episode_steps is not None and self._steps >= self.max_episode_steps and not terminated
        return self._format_obs(self._last_state_obs), reward, terminated, truncated, self._info(newly)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.kitchen.render()

    def close(self) -> None:
        self.kitchen.close()

    def set_tasks(self, tasks: Sequence[str]) -> None:
        """
        Change the ordered subtasks (takes effect at the next ``reset``); the number of subtasks may only change
        with ``obs_type="state"``, whose observation does not depend on them.
        """
        tasks = validate_tasks(tasks)
        if self.obs_type == "dict" and sum(len(SUBTASK_INDICES[t]) for t in tasks) != len(self._desired_goal):
            raise ValueError("With obs_type='dict' the new subtasks must have the same goal size as the old ones")
        self.tasks = tasks
        self._desired_goal = np.concatenate([SUBTASK_GOALS[t] for t in self.tasks])

    # ------------------------------------------------------------------ simulator state
    @property
    def state_observation(self) -> np.ndarray:
        """The latest 59-d state vector (also when ``obs_type="dict"``)."""
        return self._last_state_obs.copy()

    @property
    def tasks_completed(self) -> int:
        """Number of subtasks of ``tasks`` completed in order so far."""
        return self._n_done

    def get_sim_state(self) -> np.ndarray:
        """:return: the simulator's integration state (float64, 396 floats), see :func:`get_sim_state`."""
        return get_sim_state(self.model, self.data)

    def set_sim_state(self, state: np.ndarray) -> Any:
        """
        Restore a simulator state and return the observation it gives. The ordered-task progress is re-derived
        from the restored configuration (subtasks holding now, in order).
        """
        set_sim_state(self.model, self.data, state)
        self._n_done = 0
        obs = self.observe()
        self._advance()
        return obs


def make_kitchen_env(
    tasks: Sequence[str] = TARGET_TASKS,
    max_episode_steps: int | None = 280,
    pixels: bool = False,
    image_size: int = 64,
    frame_stack: int = 1,
    keep_state: bool = False,
    obs_type: str = "state",
    **kwargs: Any,
) -> gym.Env:
    """
    Build the ordered kitchen task, optionally with rendered frames as observations.

    :param tasks: subtasks in order
    :param max_episode_steps: episode length limit
    :param pixels: observe channels-first uint8 frames (see :class:`sb3_extract.envs.pixels.KitchenPixelObservation`)
    :param image_size: frame height and width when ``pixels``
    :param frame_stack: number of stacked frames when ``pixels`` (4 in the paper)
    :param keep_state: with ``pixels``, observe ``{"image": ..., "state": ...}``
    :param obs_type: ``"state"`` or ``"dict"`` (without pixels)
    :param kwargs: passed to :class:`KitchenTaskEnv`
    :return: the environment
    """
    env: gym.Env = KitchenTaskEnv(tasks=tasks, max_episode_steps=max_episode_steps, obs_type=obs_type, **kwargs)
    if pixels:
        env = KitchenPixelObservation(env, width=image_size, height=image_size, frame_stack=frame_stack, keep_state=keep_state)
    return env


def render_states(
    states: Sequence[np.ndarray] | np.ndarray,
    width: int = 64,
    height: int = 64,
    camera: dict[str, Any] | None = None,
    model: Any = None,
) -> np.ndarray:
    """
    Render frames from recorded simulator states (``infos["sim_state"]`` of a kitchen dataset), with the same settings
    as :class:`~sb3_extract.envs.pixels.KitchenPixelObservation`.

    :param states: (N, state size) float64 states from :func:`get_sim_state`
    :param width: frame width
    :param height: frame height
    :param camera: free-camera parameters
    :param model: ``mujoco.MjModel`` to render with (default: a fresh kitchen model)
    :return: uint8 frames (N, H, W, 3)
    :raises ValueError: if the states do not fit the model
    """
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2:
        raise ValueError(f"states must be a 2-D array (N, state size), got shape {states.shape}")
    owner = None
    if model is None:
        owner = KitchenTaskEnv()
        model = owner.model
    expected = mujoco.mj_stateSize(model, SIM_STATE_SPEC)
    if states.shape[1] != expected:
        raise ValueError(f"states have {states.shape[1]} values, the kitchen's integration state has {expected}")
    data = mujoco.MjData(model)
    renderer = KitchenRenderer(model, width, height, camera)
    frames = np.empty((len(states), int(height), int(width), 3), dtype=np.uint8)
    try:
        for i, state in enumerate(states):
            mujoco.mj_setState(model, data, state, SIM_STATE_SPEC)
            frames[i] = renderer.render(data)
    finally:
        renderer.close()
        if owner is not None:
            owner.close()
    return frames


def register_envs() -> None:
    """Register ``sb3_extract/KitchenMKBL-v0`` (the paper's target task); calling it again does nothing."""
    if KITCHEN_TARGET_ENV_ID in gym.registry:
        return
    # the TimeLimit of gym.make does the 280-step truncation, so `gym.make(id, max_episode_steps=n)` works
    gym.register(
        id=KITCHEN_TARGET_ENV_ID,
        entry_point="sb3_extract.envs.kitchen:KitchenTaskEnv",
        max_episode_steps=280,
        kwargs={"max_episode_steps": None},
    )
