"""Scripted experts for robosuite tasks through the ``OSC_POSE`` controller (Lift, Stack, PickPlaceCan).

Each expert is a small state machine over way-points in the world frame, read from robosuite's observables
(``robot0_eef_pos``, ``robot0_eef_quat``, the objects' ``*_pos`` / ``*_quat``). One control step towards a
way-point ``p*`` with the hand held at orientation ``R*``:

.. math::

    a_{xyz} = \\mathrm{clip}_{\\|\\cdot\\| \\le v}\\big(k_p (p^* - p) / s_p\\big), \\qquad
    a_{rot} = \\mathrm{clip}\\big(k_r \\log(R^* R^\\top) / s_r, -1, 1\\big), \\qquad a_g = \\pm 1

with ``s_p = 0.05`` m and ``s_r = 0.5`` rad, the OSC controller's scaling of a unit input (robot base frame = world
axes for robosuite's single-arm tasks). ``R*`` is the start orientation (hand pointing down) turned about the
vertical to the object's yaw (modulo 90 degrees, cubes being symmetric), so the fingers close on two faces.

The experts are not perfect; :func:`success_rate` measures them. Gaussian action noise (``noise``) and a randomised
approach height make demonstrations varied, as human teleoperation data is.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

POS_SCALE = 0.05  # metres per unit OSC_POSE input (robosuite's default output_max)
ROT_SCALE = 0.5  # radians per unit OSC_POSE input
OPEN, CLOSE = -1.0, 1.0


def _quat_xyzw(quat: np.ndarray) -> Rotation:
    # robosuite observables use (x, y, z, w) quaternions, as scipy does
    return Rotation.from_quat(np.asarray(quat, dtype=np.float64))


def _yaw_mod_90(quat: np.ndarray) -> float:
    """Yaw of a box about the world z axis, folded into [-45, 45) degrees (a cube looks the same every 90)."""
    # heading of the box's x axis in the table plane (no Euler angles: no gimbal lock for a tilted box)
    x_axis = _quat_xyzw(quat).as_matrix()[:, 0]
    yaw = np.arctan2(x_axis[1], x_axis[0])
    return float((yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4)


@dataclass
class ExpertConfig:
    """Gains and tolerances of the scripted experts."""

    pos_gain: float = 1.0
    """``k_p``: fraction of the position error commanded per step."""
    rot_gain: float = 1.0
    """``k_r``: fraction of the orientation error commanded per step."""
    max_speed: float = 1.0
    """Largest norm of ``a_xyz`` (1.0 = 5 cm per step)."""
    pos_tol: float = 0.012
    """Way-point reached below this distance (m)."""
    hover: float = 0.10
    """Approach height above the object (m); randomised by +-30% per episode."""
    grasp_steps: int = 8
    """Steps spent closing the gripper."""
    lift_height: float = 0.15
    """Height above the table the object is lifted to (m)."""
    noise: float = 0.0
    """Standard deviation of Gaussian noise added to the arm action."""
    align_yaw: bool = True
    """Turn the hand to the object's yaw before grasping."""


class _WaypointExpert(ABC):
    """Base class: ``reset(raw_obs)`` at the start of an episode, then ``act(raw_obs)`` every step."""

    def __init__(self, config: ExpertConfig | None = None, seed: int | None = None) -> None:
        self.config = config or ExpertConfig()
        self.rng = np.random.default_rng(seed)
        self.phase = 0
        self._timer = 0
        self._hover = self.config.hover
        self._start_rot = Rotation.identity()

    @property
    def done(self) -> bool:
        """Whether the script has reached its last phase."""
        return self.phase >= self.n_phases - 1

    n_phases = 1

    def reset(self, raw_obs: dict[str, Any]) -> None:
        """Start a new episode from robosuite observation ``raw_obs``."""
        self.phase = 0
        self._timer = 0
        self._hover = self.config.hover * float(self.rng.uniform(0.7, 1.3))
        self._start_rot = _quat_xyzw(raw_obs["robot0_eef_quat"])

    def _target_rotation(self, yaw: float) -> Rotation:
        if not self.config.align_yaw:
            return self._start_rot
        return Rotation.from_euler("z", yaw) * self._start_rot

    def _move(self, raw_obs: dict[str, Any], target: np.ndarray, rot: Rotation, gripper: float) -> np.ndarray:
        cfg = self.config
        pos = np.asarray(raw_obs["robot0_eef_pos"], dtype=np.float64)
        a_pos = cfg.pos_gain * (target - pos) / POS_SCALE
        norm = np.linalg.norm(a_pos)
        if norm > cfg.max_speed:
            a_pos *= cfg.max_speed / norm
        rot_err = (rot * _quat_xyzw(raw_obs["robot0_eef_quat"]).inv()).as_rotvec()
        a_rot = np.clip(cfg.rot_gain * rot_err / ROT_SCALE, -1.0, 1.0)
        action = np.concatenate([a_pos, a_rot, [gripper]])
        if cfg.noise > 0:
            action[:6] += self.rng.normal(0.0, cfg.noise, 6)
        return np.clip(action, -1.0, 1.0)

    def _reached(self, raw_obs: dict[str, Any], target: np.ndarray, tol: float | None = None) -> bool:
        tol = self.config.pos_tol if tol is None else tol
        return bool(np.linalg.norm(np.asarray(raw_obs["robot0_eef_pos"]) - target) < tol)

    def _wait(self, steps: int) -> bool:
        self._timer += 1
        if self._timer >= steps:
            self._timer = 0
            return True
        return False

    @abstractmethod
    def act(self, raw_obs: dict[str, Any]) -> np.ndarray:
        """The next OSC action for the task's current phase."""


class LiftExpert(_WaypointExpert):
    """Lift: hover over the cube, descend, close, lift ``lift_height`` above the start height of the cube."""

    n_phases = 5
    PHASES = ("hover", "descend", "grasp", "lift", "hold")

    def reset(self, raw_obs: dict[str, Any]) -> None:
        super().reset(raw_obs)
        self._table_z = float(raw_obs["cube_pos"][2])

    def act(self, raw_obs: dict[str, Any]) -> np.ndarray:
        cfg = self.config
        cube = np.asarray(raw_obs["cube_pos"], dtype=np.float64)
        rot = self._target_rotation(_yaw_mod_90(raw_obs["cube_quat"]))
        if self.phase == 0:
            target = cube + [0.0, 0.0, self._hover]
            if self._reached(raw_obs, target, 2 * cfg.pos_tol):
                self.phase = 1
            return self._move(raw_obs, target, rot, OPEN)
        if self.phase == 1:
            target = cube + [0.0, 0.0, -0.005]
            if self._reached(raw_obs, target, 0.008):
                self.phase = 2
            return self._move(raw_obs, target, rot, OPEN)
        eef = np.asarray(raw_obs["robot0_eef_pos"], dtype=np.float64)
        if self.phase == 2:
            if self._wait(cfg.grasp_steps):
                self.phase = 3
            return self._move(raw_obs, eef, rot, CLOSE)
        target = np.array([eef[0], eef[1], self._table_z + cfg.lift_height])
        if self.phase == 3 and self._reached(raw_obs, target, 0.02):
            self.phase = 4
        return self._move(raw_obs, target, rot, CLOSE)


class StackExpert(_WaypointExpert):
    """Stack: pick the red cube A, carry it over the green cube B, lower it onto B and open the gripper."""

    n_phases = 8
    PHASES = ("hover", "descend", "grasp", "lift", "carry", "lower", "release", "retreat")

    def act(self, raw_obs: dict[str, Any]) -> np.ndarray:
        cfg = self.config
        cube_a = np.asarray(raw_obs["cubeA_pos"], dtype=np.float64)
        cube_b = np.asarray(raw_obs["cubeB_pos"], dtype=np.float64)
        eef = np.asarray(raw_obs["robot0_eef_pos"], dtype=np.float64)
        if self.phase == 0:
            rot = self._target_rotation(_yaw_mod_90(raw_obs["cubeA_quat"]))
            target = cube_a + [0.0, 0.0, self._hover]
            if self._reached(raw_obs, target, 2 * cfg.pos_tol):
                self.phase = 1
            return self._move(raw_obs, target, rot, OPEN)
        if self.phase == 1:
            rot = self._target_rotation(_yaw_mod_90(raw_obs["cubeA_quat"]))
            self._grasp_rot = rot
            target = cube_a + [0.0, 0.0, -0.005]
            if self._reached(raw_obs, target, 0.008):
                self.phase = 2
            return self._move(raw_obs, target, rot, OPEN)
        if self.phase == 2:
            if self._wait(cfg.grasp_steps):
                self.phase = 3
            return self._move(raw_obs, eef, self._grasp_rot, CLOSE)
        # carrying: the hand turns to cube B's yaw so that the faces line up when A lands
        place_rot = self._target_rotation(_yaw_mod_90(raw_obs["cubeB_quat"]))
        # cube A's centre ends one cube height (A's and B's half sizes, about 2 cm each) above B's centre
        offset = eef - cube_a
        above_b = cube_b + [0.0, 0.0, 0.05] + offset
        if self.phase == 3:
            target = np.array([eef[0], eef[1], cube_b[2] + cfg.lift_height])
            if self._reached(raw_obs, target, 0.03):
                self.phase = 4
            return self._move(raw_obs, target, self._grasp_rot, CLOSE)
        if self.phase == 4:
            target = np.array([above_b[0], above_b[1], cube_b[2] + cfg.lift_height])
            if self._reached(raw_obs, target, 0.01):
                self.phase = 5
            return self._move(raw_obs, target, place_rot, CLOSE)
        if self.phase == 5:
            if self._reached(raw_obs, above_b, 0.008):
                self.phase = 6
            return self._move(raw_obs, above_b, place_rot, CLOSE)
        if self.phase == 6:
            if self._wait(cfg.grasp_steps):
                self.phase = 7
            return self._move(raw_obs, eef, place_rot, OPEN)
        return self._move(raw_obs, eef + [0.0, 0.0, 0.05], place_rot, OPEN)


class PickPlaceCanExpert(_WaypointExpert):
    """PickPlaceCan: pick the can from the left bin, carry it high over its target bin, lower it, release, retreat.

    The target bin position is not an observable: :meth:`set_target` takes it from the robosuite env
    (``target_bin_placements``); :func:`run_episode` calls it.
    """

    n_phases = 8
    PHASES = ("hover", "descend", "grasp", "lift", "carry", "lower", "release", "retreat")
    carry_height = 0.25  # above the bins' floor, clear of the bin walls

    def __init__(self, config: ExpertConfig | None = None, seed: int | None = None) -> None:
        super().__init__(config, seed)
        self.target: np.ndarray | None = None

    def set_target(self, robosuite_env: Any) -> None:
        """Read the can's target position (centre of its bin quadrant) from robosuite's ``PickPlace`` env."""
        self.target = np.asarray(robosuite_env.target_bin_placements[robosuite_env.object_to_id["can"]], dtype=np.float64)

    def act(self, raw_obs: dict[str, Any]) -> np.ndarray:
        if self.target is None:
            raise RuntimeError("PickPlaceCanExpert needs set_target(env.robosuite_env) before acting")
        cfg = self.config
        can = np.asarray(raw_obs["Can_pos"], dtype=np.float64)
        eef = np.asarray(raw_obs["robot0_eef_pos"], dtype=np.float64)
        rot = self._start_rot  # a cylinder: any yaw grasps it
        high = self.target[2] + self.carry_height
        if self.phase == 0:
            target = can + [0.0, 0.0, self._hover]
            if self._reached(raw_obs, target, 2 * cfg.pos_tol):
                self.phase = 1
            return self._move(raw_obs, target, rot, OPEN)
        if self.phase == 1:
            target = can + [0.0, 0.0, 0.01]
            if self._reached(raw_obs, target, 0.01):
                self.phase = 2
            return self._move(raw_obs, target, rot, OPEN)
        if self.phase == 2:
            if self._wait(cfg.grasp_steps):
                self.phase = 3
            return self._move(raw_obs, eef, rot, CLOSE)
        if self.phase == 3:
            target = np.array([eef[0], eef[1], high])
            if self._reached(raw_obs, target, 0.03):
                self.phase = 4
            return self._move(raw_obs, target, rot, CLOSE)
        above = np.array([self.target[0], self.target[1], high]) + (eef - can) * [1.0, 1.0, 0.0]
        if self.phase == 4:
            # the bin quadrant is wide (success within a quarter bin of its centre): a coarse xy tolerance does
            if np.linalg.norm((eef - above)[:2]) < 0.03:
                self.phase = 5
            return self._move(raw_obs, above, rot, CLOSE)
        drop = np.array([above[0], above[1], self.target[2] + 0.12])
        if self.phase == 5:
            # lowered far enough, or the can already rests on the bin floor
            if eef[2] < drop[2] + 0.01 or self._wait(40):
                self._timer = 0
                self.phase = 6
            return self._move(raw_obs, drop, rot, CLOSE)
        if self.phase == 6:
            if self._wait(cfg.grasp_steps):
                self.phase = 7
            return self._move(raw_obs, eef, rot, OPEN)
        return self._move(raw_obs, np.array([eef[0], eef[1], high]), rot, OPEN)


EXPERTS: dict[str, type[_WaypointExpert]] = {"Lift": LiftExpert, "Stack": StackExpert, "PickPlaceCan": PickPlaceCanExpert}


def make_expert(task: str, config: ExpertConfig | None = None, seed: int | None = None) -> _WaypointExpert:
    """
    :param task: robosuite task name with a scripted expert (``Lift``, ``Stack``, ``PickPlaceCan``)
    :return: a fresh expert
    """
    if task not in EXPERTS:
        raise ValueError(f"No scripted expert for task {task!r}; available: {sorted(EXPERTS)}")
    return EXPERTS[task](config, seed=seed)


def run_episode(env: Any, expert: _WaypointExpert, seed: int | None = None, max_steps: int = 200) -> dict[str, Any]:
    """
    Roll out a scripted expert in a :class:`sb3_extract.envs.robosuite_env.RobosuiteEnv`.

    :param env: the env (not wrapped: the expert reads ``env.raw_observation``)
    :param expert: the expert
    :param seed: reset seed
    :param max_steps: step budget
    :return: ``{"success": bool, "steps": int, "observations": [...], "actions": (T, 7), "raw": [...], "states": (T, S)}``
        where ``observations[t]``, ``raw[t]`` and ``states[t]`` are what the env showed before ``actions[t]``
    """
    obs, info = env.reset(seed=seed)
    expert.reset(env.raw_observation)
    if hasattr(expert, "set_target"):
        expert.set_target(env.robosuite_env)
    observations, actions, raws, states = [], [], [], []
    success = bool(info.get("is_success", False))
    for _ in range(max_steps):
        if success:
            break
        raw = {key: np.array(value) for key, value in env.raw_observation.items()}  # robosuite may reuse buffers
        action = expert.act(raw)
        observations.append(obs)
        raws.append(raw)
        states.append(env.get_sim_state())
        actions.append(action.astype(np.float32))
        obs, _, terminated, truncated, info = env.step(action)
        success = bool(info["is_success"])
        if terminated or truncated:
            break
    return {
        "success": success,
        "steps": len(actions),
        "observations": observations,
        "actions": np.asarray(actions, dtype=np.float32).reshape(-1, env.action_space.shape[0]),
        "raw": raws,
        "states": np.asarray(states),
    }


def success_rate(
    task: str = "Lift", n_episodes: int = 20, seed: int = 0, max_steps: int = 200, config: ExpertConfig | None = None
) -> tuple[float, float]:
    """
    Measure a scripted expert on state observations.

    :return: success rate and mean episode length (steps, successful or not)
    """
    from sb3_extract.envs.robosuite_env import RobosuiteEnv

    env = RobosuiteEnv(task, obs_keys=("state",), seed=seed)
    expert = make_expert(task, config, seed=seed)
    try:
        results = [run_episode(env, expert, seed=seed + i, max_steps=max_steps) for i in range(n_episodes)]
    finally:
        env.close()
    return float(np.mean([r["success"] for r in results])), float(np.mean([r["steps"] for r in results]))


__all__ = [
    "EXPERTS",
    "ExpertConfig",
    "LiftExpert",
    "PickPlaceCanExpert",
    "StackExpert",
    "make_expert",
    "run_episode",
    "success_rate",
]
