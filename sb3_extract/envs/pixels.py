"""Rendered RGB observations of the kitchen, cheap enough for a CPU, identical for datasets and evaluation.

MuJoCo renders on the CPU here (Mesa through EGL or OSMesa). With the kitchen model's own quality settings (4096-px
shadow maps, 8x multisampling, a 2560x1920 offscreen buffer) one frame takes about a second; :func:`cheap_render_settings`
turns shadows, multisampling and reflections off and sizes the offscreen buffer to the image, which gives tens of
frames per second at 64x64 (see ``benchmarks/kitchen_experts.py``). Frames then look brighter than the model's default
renders, so every frame the package produces goes through the same settings: :class:`KitchenPixelObservation` for
environments and :func:`sb3_extract.envs.kitchen.render_states` for datasets (this module imports no world: the
kitchen and robosuite adapters import it).

The kitchen's ``step()`` does not run ``mj_forward`` after its last physics substep, so positions lag the state by one
substep; both paths call ``mj_forward`` before rendering, so a frame re-rendered from a recorded state is exactly the
frame seen online.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering unless the user chose a backend

from collections import deque  # noqa: E402
from typing import Any

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402

#: the kitchen's default free camera (gymnasium-robotics' ``DEFAULT_CAMERA_CONFIG``)
DEFAULT_CAMERA: dict[str, Any] = {"distance": 2.2, "azimuth": 70.0, "elevation": -35.0, "lookat": (-0.2, 0.5, 2.0)}


def cheap_render_settings(model: Any, width: int, height: int) -> None:
    """
    Make rendering cheap: no shadows, no multisampling, no reflections, an offscreen buffer of the image's size.
    Only visual fields of the model change; the physics is untouched.

    :param model: ``mujoco.MjModel`` (modified in place)
    :param width: image width
    :param height: image height
    """
    model.vis.quality.shadowsize = 0
    model.vis.quality.offsamples = 0
    model.light_castshadow[:] = 0
    model.mat_reflectance[:] = 0
    model.vis.global_.offwidth = int(width)
    model.vis.global_.offheight = int(height)


def make_camera(camera: dict[str, Any] | None = None) -> Any:
    """
    :param camera: free-camera parameters (``distance``, ``azimuth``, ``elevation``, ``lookat``); default
        :data:`DEFAULT_CAMERA`
    :return: ``mujoco.MjvCamera``
    """
    params = dict(DEFAULT_CAMERA if camera is None else camera)
    unknown = set(params) - set(DEFAULT_CAMERA)
    if unknown:
        raise ValueError(f"Unknown camera parameter(s) {sorted(unknown)}; valid: {sorted(DEFAULT_CAMERA)}")
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance = float(params.get("distance", DEFAULT_CAMERA["distance"]))
    cam.azimuth = float(params.get("azimuth", DEFAULT_CAMERA["azimuth"]))
    cam.elevation = float(params.get("elevation", DEFAULT_CAMERA["elevation"]))
    cam.lookat[:] = np.asarray(params.get("lookat", DEFAULT_CAMERA["lookat"]), dtype=np.float64)
    return cam


class KitchenRenderer:
    """
    Renders frames of a kitchen model with the cheap settings.

    :param model: ``mujoco.MjModel`` (its visual settings are changed, see :func:`cheap_render_settings`)
    :param width: image width
    :param height: image height
    :param camera: free-camera parameters
    """

    def __init__(self, model: Any, width: int = 64, height: int = 64, camera: dict[str, Any] | None = None) -> None:
        if width <= 0 or height <= 0:
            raise ValueError(f"Image size must be positive, got {width}x{height}")
        self.model = model
        self.width, self.height = int(width), int(height)
        cheap_render_settings(model, self.width, self.height)
        self.camera = make_camera(camera)
        self._renderer = mujoco.Renderer(model, height=self.height, width=self.width)

    def render(self, data: Any) -> np.ndarray:
        """
        :param data: ``mujoco.MjData`` (``mj_forward`` is run on it first)
        :return: uint8 frame (H, W, 3)
        """
        mujoco.mj_forward(self.model, data)
        self._renderer.update_scene(data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()


class KitchenPixelObservation(gym.ObservationWrapper):
    """
    Observe rendered frames of a MuJoCo env such as :class:`~sb3_extract.envs.kitchen.KitchenTaskEnv`, channels first
    (SB3 then does not transpose them): ``Box(0, 255, (3 * frame_stack, H, W), uint8)``, the newest frame last. With
    ``keep_state=True`` the observation is ``{"image": frames, "state": the wrapped observation}``.

    :param env: the kitchen env (possibly wrapped)
    :param width: frame width
    :param height: frame height
    :param frame_stack: number of frames stacked (4 in the paper)
    :param keep_state: also return the state observation
    :param camera: free-camera parameters
    """

    def __init__(
        self,
        env: gym.Env,
        width: int = 64,
        height: int = 64,
        frame_stack: int = 1,
        keep_state: bool = False,
        camera: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(env)
        if frame_stack < 1:
            raise ValueError(f"frame_stack must be at least 1, got {frame_stack}")
        base = env.unwrapped
        if not hasattr(base, "model") or not hasattr(base, "data"):
            raise ValueError(f"KitchenPixelObservation needs a MuJoCo env with .model and .data, got {type(base).__name__}")
        self.renderer = KitchenRenderer(base.model, width, height, camera)
        self.frame_stack = int(frame_stack)
        self.keep_state = bool(keep_state)
        image_space = spaces.Box(0, 255, shape=(3 * self.frame_stack, int(height), int(width)), dtype=np.uint8)
        if keep_state:
            self.observation_space = spaces.Dict({"image": image_space, "state": env.observation_space})
        else:
            self.observation_space = image_space
        self._frames: deque[np.ndarray] = deque(maxlen=self.frame_stack)

    def _frame(self) -> np.ndarray:
        return np.transpose(self.renderer.render(self.env.unwrapped.data), (2, 0, 1))  # type: ignore[attr-defined]

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        frame = self._frame()
        self._frames.clear()
        for _ in range(self.frame_stack):
            self._frames.append(frame)
        return self._pack(obs), info

    def observation(self, observation: Any) -> Any:
        self._frames.append(self._frame())
        return self._pack(observation)

    def _pack(self, observation: Any) -> Any:
        image = np.concatenate(list(self._frames), axis=0)
        if self.keep_state:
            return {"image": image, "state": observation}
        return image

    def close(self) -> None:
        self.renderer.close()
        super().close()
