"""A Gymnasium env over robosuite (Franka Panda, operational-space control), as in EXTRACT's LIBERO experiments.

Action: robosuite's ``OSC_POSE`` controller input ``a in [-1, 1]^7``, ``a = (dx, dy, dz, dax, day, daz, g)``: an
end-effector displacement in the robot base frame (``0.05 m`` and ``0.5 rad`` per unit, per control step at
``control_freq`` Hz) and a gripper command (``-1`` open, ``+1`` close).

Reward: sparse, ``r_t = 1[success(s_{t+1})]``; the episode terminates on success (``terminate_on_success``), so the
return is 1 for a solved episode and 0 otherwise.

Observation, chosen by ``obs_keys`` (the same rule as :func:`sb3_extract.offline.segments.obs_spec_for`, so a
skill library pretrained on data recorded with this env accepts it):

* ``"state"``: float32 ``(D,)``, the robosuite observables named by ``state_keys`` concatenated in that order;
* ``"image"``: uint8 ``(3 * frame_stack, H, W)``, the last ``frame_stack`` frames of camera ``camera``, oldest first,
  channels first, upright (robosuite renders them upside down; they are flipped here);
* ``"language"``: float32 ``(384,)``, the embedding of the task instruction (:mod:`sb3_extract.language`).

A single ``"state"`` or ``"image"`` key gives a ``Box`` observation, anything else a ``Dict``.

robosuite is imported only when an env is built, so this module (and its registration table) loads without the
``robosuite`` extra.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

ROBOSUITE_EXTRA_HINT = (
    "pip install 'sb3-extract[robosuite]', or, to keep numpy>=2 (robosuite 1.5.2 pins mink==0.0.5, which wants "
    "numpy<2 and is only used by a humanoid IK): pip install robosuite==1.5.2 --no-deps && pip install numba "
    "termcolor opencv-python-headless 'mujoco<=3.9.0'"
)

#: default instruction of each supported task (what the ``"language"`` key embeds)
TASK_INSTRUCTIONS: dict[str, str] = {
    "Lift": "lift the red cube",
    "Stack": "stack the red cube on top of the green cube",
    "PickPlaceCan": "pick up the can and place it in its bin",
    "PickPlaceMilk": "pick up the milk carton and place it in its bin",
    "PickPlaceBread": "pick up the bread and place it in its bin",
    "PickPlaceCereal": "pick up the cereal box and place it in its bin",
    "NutAssemblySquare": "put the square nut on the square peg",
    "Door": "open the door",
}
#: robosuite observables forming ``"state"`` by default: end-effector pose, gripper fingers and the task's objects
DEFAULT_STATE_KEYS: tuple[str, ...] = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object-state")
OBS_KEYS: tuple[str, ...] = ("image", "state", "language")


def import_robosuite() -> Any:
    """Import robosuite (quietly) or raise an ``ImportError`` naming the extra to install."""
    try:
        import robosuite
    except ImportError as exc:
        raise ImportError(f"The robosuite environments need robosuite 1.5: {ROBOSUITE_EXTRA_HINT}") from exc
    # robosuite logs every controller part a one-arm robot lacks at each make(); keep warnings about real problems
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    return robosuite


def make_controller_config(controller: str = "OSC_POSE", robot: str = "Panda") -> dict[str, Any]:
    """
    robosuite 1.5 composite controller config with ``controller`` driving the robot's right (only) arm.

    :param controller: a robosuite part controller (``OSC_POSE``, ``OSC_POSITION``, ``JOINT_VELOCITY``, ...)
    :param robot: robosuite robot name
    """
    import_robosuite()
    from robosuite.controllers import load_part_controller_config
    from robosuite.controllers.composite.composite_controller_factory import refactor_composite_controller_config

    try:
        part = load_part_controller_config(default_controller=controller)
    except Exception as exc:  # robosuite raises AssertionError / FileNotFoundError for unknown names
        raise ValueError(f"Unknown robosuite controller {controller!r} (e.g. 'OSC_POSE', 'JOINT_VELOCITY'): {exc}") from exc
    return refactor_composite_controller_config(part, robot, ["right"])


class RobosuiteEnv(gym.Env):
    """
    A robosuite manipulation task as a Gymnasium env (see the module docstring for actions, reward, observations).

    :param task: robosuite environment name (``Lift``, ``Stack``, ``PickPlaceCan``, ...)
    :param obs_keys: which of ``"image"``, ``"state"``, ``"language"`` to observe
    :param robot: robosuite robot (single arm)
    :param controller: robosuite arm controller (the paper's LIBERO setting: ``OSC_POSE``)
    :param camera: camera for ``"image"``
    :param image_size: frame height and width
    :param frame_stack: frames stacked on the channel axis
    :param state_keys: robosuite observables forming ``"state"``
    :param instruction: task instruction (default: ``TASK_INSTRUCTIONS[task]``)
    :param language_embedding: the instruction's embedding, to skip loading the sentence model
    :param language_model: sentence-transformers model for the embedding (``None``: bundled all-MiniLM-L6-v2)
    :param max_episode_steps: truncate after this many steps (``None``: never; ``gym.make`` adds a ``TimeLimit``)
    :param terminate_on_success: end the episode at the first success
    :param control_freq: control steps per second
    :param fast_render: cheap rendering settings (see :func:`sb3_extract.envs.pixels.cheap_render_settings`)
    :param render_mode: ``None`` or ``"rgb_array"`` (frames of ``camera`` at ``image_size``)
    :param seed: seed of robosuite's random object placement (``reset(seed=...)`` re-seeds it)
    :param robosuite_kwargs: further arguments of ``robosuite.make`` (e.g. ``initialization_noise``)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        task: str = "Lift",
        obs_keys: Sequence[str] = ("state",),
        robot: str = "Panda",
        controller: str = "OSC_POSE",
        camera: str = "agentview",
        image_size: int = 84,
        frame_stack: int = 2,
        state_keys: Sequence[str] = DEFAULT_STATE_KEYS,
        instruction: str | None = None,
        language_embedding: np.ndarray | Sequence[float] | None = None,
        language_model: str | None = None,
        max_episode_steps: int | None = None,
        terminate_on_success: bool = True,
        control_freq: int = 20,
        fast_render: bool = True,
        render_mode: str | None = None,
        seed: int | None = None,
        **robosuite_kwargs: Any,
    ) -> None:
        super().__init__()
        if isinstance(obs_keys, str):
            obs_keys = (obs_keys,)
        self.obs_keys = tuple(obs_keys)
        unknown = sorted(set(self.obs_keys) - set(OBS_KEYS))
        if unknown or not self.obs_keys or len(set(self.obs_keys)) != len(self.obs_keys):
            raise ValueError(f"obs_keys must be distinct names among {list(OBS_KEYS)}, got {list(self.obs_keys)}")
        if self.obs_keys == ("language",):
            raise ValueError("obs_keys=('language',) observes nothing of the scene: add 'state' and/or 'image'")
        if image_size < 8 or frame_stack < 1:
            raise ValueError(f"image_size must be >= 8 and frame_stack >= 1, got {image_size} and {frame_stack}")
        if max_episode_steps is not None and int(max_episode_steps) < 1:
            raise ValueError(f"max_episode_steps must be positive or None, got {max_episode_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task = task
        self.camera = camera
        self.image_size = int(image_size)
        self.frame_stack = int(frame_stack)
        self.state_keys = tuple(state_keys)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode = render_mode
        self.fast_render = bool(fast_render)
        self.instruction = instruction if instruction is not None else TASK_INSTRUCTIONS.get(task)
        self.use_camera = "image" in self.obs_keys

        robosuite = import_robosuite()
        if task not in robosuite.ALL_ENVIRONMENTS:
            raise ValueError(f"Unknown robosuite task {task!r}; available: {sorted(robosuite.ALL_ENVIRONMENTS)}")
        offscreen = self.use_camera or render_mode == "rgb_array"
        camera_kwargs: dict[str, Any] = {}
        if self.use_camera:
            camera_kwargs = dict(camera_names=camera, camera_heights=self.image_size, camera_widths=self.image_size)
        self._env = robosuite.make(
            task,
            robots=robot,
            controller_configs=make_controller_config(controller, robot),
            has_renderer=False,
            has_offscreen_renderer=offscreen,
            use_camera_obs=self.use_camera,
            reward_shaping=False,
            control_freq=control_freq,
            ignore_done=True,  # this class owns termination and truncation
            hard_reset=False,  # a hard reset rebuilds the model (and renderer) at every episode: 20x slower resets
            seed=seed,
            **camera_kwargs,
            **robosuite_kwargs,
        )
        if offscreen and self.fast_render:
            self._apply_render_settings()

        raw = self._env.observation_spec()
        missing = [k for k in self.state_keys if k not in raw]
        if "state" in self.obs_keys and missing:
            raise ValueError(f"state_keys {missing} are not observables of {task}; it has {sorted(raw)}")
        low, high = self._env.action_spec
        self.action_low = np.asarray(low, np.float32)
        self.action_high = np.asarray(high, np.float32)
        self.action_space = spaces.Box(self.action_low, self.action_high, dtype=np.float32)

        self.language_embedding: np.ndarray | None = None
        if "language" in self.obs_keys:
            self.language_embedding = self._language(language_embedding, language_model)

        subspaces: dict[str, spaces.Space] = {}
        for key in self.obs_keys:
            if key == "state":
                dim = int(sum(np.asarray(raw[k]).size for k in self.state_keys))
                subspaces[key] = spaces.Box(-np.inf, np.inf, (dim,), dtype=np.float32)
            elif key == "image":
                shape = (3 * self.frame_stack, self.image_size, self.image_size)
                subspaces[key] = spaces.Box(0, 255, shape, dtype=np.uint8)
            else:
                assert self.language_embedding is not None
                subspaces[key] = spaces.Box(-np.inf, np.inf, self.language_embedding.shape, dtype=np.float32)
        if len(subspaces) == 1:
            self.observation_space: spaces.Space = next(iter(subspaces.values()))
        else:
            self.observation_space = spaces.Dict({k: subspaces[k] for k in sorted(subspaces)})

        self._frames: deque[np.ndarray] = deque(maxlen=self.frame_stack)
        self._raw: dict[str, Any] = {}
        self._steps = 0
        self._needs_reset = True

    # ------------------------------------------------------------------ helpers
    def _apply_render_settings(self) -> None:
        from sb3_extract.envs.pixels import cheap_render_settings  # mujoco is imported only with robosuite

        cheap_render_settings(self._env.sim.model._model, self.image_size, self.image_size)
        context = getattr(self._env.sim, "_render_context_offscreen", None)
        if context is not None:  # rebuild the GL buffers at the new size
            context.con.free()
            context._set_mujoco_context_and_buffers()

    def _make_current(self) -> None:
        # robosuite renders into whichever GL context is current: with several envs in one process (or one closed
        # before), frames would come from another env's buffers
        context = getattr(self._env.sim, "_render_context_offscreen", None)
        if context is not None:
            context.gl_ctx.make_current()

    def _language(self, embedding: Any, model: str | None) -> np.ndarray:
        if embedding is not None:
            vector = np.asarray(embedding, dtype=np.float32)
            if vector.ndim != 1 or not np.isfinite(vector).all():
                raise ValueError(f"language_embedding must be a finite 1-D vector, got shape {vector.shape}")
            return vector
        if self.instruction is None:
            raise ValueError(f"Task {self.task!r} has no default instruction: pass instruction= or language_embedding=")
        from sb3_extract.language import default_embedder

        return default_embedder(model).embed_one(self.instruction)

    def _frame(self, raw: dict[str, Any]) -> np.ndarray:
        # robosuite (OpenGL convention) renders bottom row first: flip to upright, then channels first
        image = np.asarray(raw[f"{self.camera}_image"])[::-1]
        return np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.uint8)

    def _observation(self) -> Any:
        out: dict[str, np.ndarray] = {}
        for key in self.obs_keys:
            if key == "state":
                out[key] = np.concatenate([np.asarray(self._raw[k], dtype=np.float32).ravel() for k in self.state_keys])
            elif key == "image":
                out[key] = np.concatenate(list(self._frames), axis=0)
            else:
                assert self.language_embedding is not None
                out[key] = self.language_embedding.copy()
        if len(out) == 1:
            return next(iter(out.values()))
        return {k: out[k] for k in sorted(out)}

    @property
    def robosuite_env(self) -> Any:
        """The wrapped robosuite environment (for scripted experts and state access)."""
        return self._env

    @property
    def raw_observation(self) -> dict[str, Any]:
        """The latest robosuite observation dict (every observable, images upside down as robosuite gives them)."""
        return dict(self._raw)

    def is_success(self) -> bool:
        """Whether the task is solved in the current state (robosuite's ``_check_success``)."""
        return bool(self._env._check_success())

    def get_sim_state(self) -> np.ndarray:
        """:return: the flattened simulator state ``[time, qpos, qvel]`` (robomimic/LIBERO ``states``)."""
        return np.asarray(self._env.sim.get_state().flatten(), dtype=np.float64)

    def set_sim_state(self, state: np.ndarray) -> Any:
        """
        Restore a state from :meth:`get_sim_state` (e.g. a dataset's ``states[t]``) and re-read every observable.
        An episode starts from it: the frame stack holds this state's frame alone and the step count restarts, as
        after a reset. Observables match the recorded ones to about 1e-3 (robosuite samples its sensors during the
        control period, not at its end), frames to about 1/255 on average.

        :return: the observation in this state
        :raises ValueError: if the vector has the wrong size for this task
        """
        state = np.asarray(state, dtype=np.float64)
        expected = self.get_sim_state().shape
        if state.shape != expected:
            raise ValueError(f"Simulator state has shape {state.shape}, expected {expected} ([time, qpos, qvel])")
        self._make_current()
        self._env.sim.set_state_from_flattened(state)
        self._env.sim.forward()
        self._raw = dict(self._env._get_observations(force_update=True))
        if self.use_camera:
            frame = self._frame(self._raw)
            self._frames.clear()
            self._frames.extend([frame] * self.frame_stack)
        self._steps = 0
        self._needs_reset = False
        return self._observation()

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            # robosuite's placement samplers and robot noise share this Generator object: re-seed it in place
            self._env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
        self._make_current()
        self._raw = dict(self._env.reset())
        self._steps = 0
        self._needs_reset = False
        if self.use_camera:
            frame = self._frame(self._raw)
            self._frames.clear()
            self._frames.extend([frame] * self.frame_stack)
        return self._observation(), {"is_success": self.is_success()}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("Call reset() before step() (and after an episode ends)")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"{self.task} actions have shape {self.action_space.shape}, got {action.shape}")
        if not np.isfinite(action).all():
            raise ValueError(f"Action contains NaN or inf: {action}")
        self._make_current()
        raw, _, _, _ = self._env.step(np.clip(action, self.action_low, self.action_high))
        self._raw = dict(raw)
        self._steps += 1
        if self.use_camera:
            self._frames.append(self._frame(self._raw))
        success = self.is_success()
        terminated = success and self.terminate_on_success
        truncated = self.max_episode_steps is not None and self._steps >= self.max_episode_steps and not terminated
        self._needs_reset = terminated or truncated
        return self._observation(), float(success), terminated, truncated, {"is_success": success}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self.use_camera and self._raw:  # the frame of the latest observation, already rendered
            return np.asarray(self._raw[f"{self.camera}_image"])[::-1].copy()
        self._make_current()
        frame = self._env.sim.render(camera_name=self.camera, width=self.image_size, height=self.image_size)
        return np.asarray(frame)[::-1].copy()

    def close(self) -> None:
        self._env.close()


#: Gymnasium ids registered by :func:`register_robosuite_envs`: id -> (kwargs, max_episode_steps)
ROBOSUITE_ENV_IDS: dict[str, tuple[dict[str, Any], int]] = {
    "sb3_extract/RobosuiteLift-v0": ({"task": "Lift", "obs_keys": ("state",)}, 150),
    "sb3_extract/RobosuiteLiftLanguage-v0": ({"task": "Lift", "obs_keys": ("image", "state", "language")}, 150),
    "sb3_extract/RobosuiteStack-v0": ({"task": "Stack", "obs_keys": ("state",)}, 300),
    "sb3_extract/RobosuiteStackLanguage-v0": ({"task": "Stack", "obs_keys": ("image", "state", "language")}, 300),
    "sb3_extract/RobosuitePickPlaceCan-v0": ({"task": "PickPlaceCan", "obs_keys": ("state",)}, 300),
    "sb3_extract/RobosuitePickPlaceCanLanguage-v0": (
        {"task": "PickPlaceCan", "obs_keys": ("image", "state", "language")},
        300,
    ),
}


def register_robosuite_envs() -> None:
    """Register :data:`ROBOSUITE_ENV_IDS` (string entry points: robosuite is imported only by ``gym.make``)."""
    for env_id, (kwargs, max_steps) in ROBOSUITE_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="sb3_extract.envs.robosuite_env:RobosuiteEnv",
                max_episode_steps=max_steps,
                kwargs=dict(kwargs),
            )


__all__ = [
    "DEFAULT_STATE_KEYS",
    "ROBOSUITE_ENV_IDS",
    "TASK_INSTRUCTIONS",
    "RobosuiteEnv",
    "import_robosuite",
    "make_controller_config",
    "register_robosuite_envs",
]
