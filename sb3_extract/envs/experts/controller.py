"""A 6-D Cartesian controller for the kitchen's Franka arm: damped least squares on the end-effector site Jacobian.

The kitchen's action is a normalised joint velocity ``a`` in [-1, 1]^9; gymnasium-robotics turns it into a position
target ``u = q_obs + a * act_rng * dt`` (``act_rng = 2``, ``dt = 0.08`` s) for stiff position actuators
(``kp = 870`` on joints 1-4, 120 on 5-7, forces saturating about 0.1 rad from the target). One control step:

.. math::

    e &= [\\mathrm{clip}(p^* - p, v\\,dt);\\ \\mathrm{clip}(\\log(R^* R^\\top), \\omega\\,dt)] \\in \\mathbb{R}^6 \\\\
    \\Delta q &= J^\\top (J J^\\top + \\lambda^2 I)^{-1} e + (I - J^+ J)\\, k_n (q_{rest} - q) \\\\
    u &= q + k_q \\Delta q + \\tau_{bias} / k_p \\\\
    a &= \\mathrm{clip}((u - q_{obs}) / (act\\_rng \\cdot dt), -1, 1)

where the bias term (gravity and Coriolis forces over the actuator gain) removes the 1-2 cm sag of a plain
position target, and ``k_q > 1`` makes up for the actuators covering only part of the gap in one step.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

N_ARM = 7
#: the model frame of the end-effector site at the kitchen's start: approach axis (site z) = world +y,
#: finger axis (site y) = world x, site x = world z
BASE_ROTATION = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the world z axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the world y axis (the gripper's approach axis at the start)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the world x axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def gripper_rotation(yaw: float = 0.0, roll: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """
    End-effector orientation: the start orientation (pointing +y) rolled about its approach axis by ``roll``, tilted
    up by ``pitch``, then turned about the world vertical by ``yaw`` (positive: towards -x),
    ``R = R_z(yaw) R_x(pitch) R_y(roll) R_0``.
    """
    return rot_z(yaw) @ rot_x(pitch) @ rot_y(roll) @ BASE_ROTATION


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix to a unit quaternion (w, x, y, z)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=np.float64).ravel())
    return quat


class CartesianController:
    """
    Damped-least-squares end-effector controller producing kitchen actions (see the module docstring).

    :param model: ``mujoco.MjModel`` of the kitchen
    :param data: ``mujoco.MjData`` (read only)
    :param damping: DLS damping ``lambda``
    :param joint_gain: ``k_q``
    :param posture_gain: ``k_n``, pull towards ``rest_qpos`` in the Jacobian's null space
    :param rest_qpos: 7 arm joint angles preferred in the null space (default: the kitchen's start posture)
    :param site: end-effector site name
    :param joint_limits: (>= 7, 2) position bounds the env enforces (intersected with the model's joint ranges)
    :param act_rng: the env's action scale (rad/s per unit action)
    :param dt: the env's control period (s)
    """

    def __init__(
        self,
        model: Any,
        data: Any,
        damping: float = 0.05,
        joint_gain: float = 1.6,
        posture_gain: float = 0.05,
        rest_qpos: np.ndarray | None = None,
        site: str = "end_effector",
        joint_limits: np.ndarray | None = None,
        act_rng: float = 2.0,
        dt: float = 0.08,
    ) -> None:
        self.model = model
        self.data = data
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise ValueError(f"Site {site!r} not in the model")
        self.damping = float(damping)
        self.joint_gain = float(joint_gain)
        self.posture_gain = float(posture_gain)
        self.kp = model.actuator_gainprm[:9, 0].copy()
        lo, hi = model.jnt_range[:N_ARM, 0].copy(), model.jnt_range[:N_ARM, 1].copy()
        if joint_limits is not None:
            # the env clips position targets tighter than the model on joints 4 and 6
            bounds = np.asarray(joint_limits, dtype=np.float64)[:N_ARM]
            lo, hi = np.maximum(lo, bounds[:, 0]), np.minimum(hi, bounds[:, 1])
        default_rest = np.array([0.15, -1.6, 1.84, -2.4, 0.26, 0.9, 1.6])
        self.rest_qpos = np.clip(default_rest if rest_qpos is None else np.asarray(rest_qpos), lo + 0.05, hi - 0.05)
        self.joint_low, self.joint_high = lo, hi
        self.step_scale = act_rng * dt
        self.dt = dt
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    @property
    def position(self) -> np.ndarray:
        """End-effector site position (world frame)."""
        return self.data.site_xpos[self.site_id].copy()

    @property
    def rotation(self) -> np.ndarray:
        """End-effector site orientation (3x3)."""
        return self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def pose_error(self, target_pos: np.ndarray, target_rot: np.ndarray) -> tuple[float, float]:
        """:return: position error (m) and orientation error (rad) to a target pose."""
        rot_err = self._rotation_error(target_rot)
        return float(np.linalg.norm(target_pos - self.position)), float(np.linalg.norm(rot_err))

    def _rotation_error(self, target_rot: np.ndarray) -> np.ndarray:
        # world-frame axis-angle of R* R^T
        q_cur = mat_to_quat(self.rotation)
        q_des = mat_to_quat(target_rot)
        q_inv = np.empty(4)
        mujoco.mju_negQuat(q_inv, q_cur)
        q_err = np.empty(4)
        mujoco.mju_mulQuat(q_err, q_des, q_inv)
        vel = np.empty(3)
        mujoco.mju_quat2Vel(vel, q_err, 1.0)
        return vel

    def joint_action(self, q_obs: np.ndarray, target_qpos: np.ndarray, gripper: float, max_step: float = 0.15) -> np.ndarray:
        """
        One kitchen action moving the arm in joint space towards ``target_qpos`` (all joints arriving together), used
        to change the arm's inverse-kinematics branch, which Cartesian control cannot do.

        :param q_obs: the 9 robot joint readings of the latest observation
        :param target_qpos: 7 arm joint angles
        :param gripper: finger opening in [0, 1]
        :param max_step: largest joint change per step (rad)
        :return: action in [-1, 1]^9
        """
        q = self.data.qpos[:9].copy()
        goal = np.clip(np.asarray(target_qpos, dtype=np.float64), self.joint_low + 0.02, self.joint_high - 0.02)
        delta = goal - q[:N_ARM]
        largest = float(np.max(np.abs(delta)))
        if largest > max_step:
            delta *= max_step / largest
        target = np.empty(9)
        target[:N_ARM] = q[:N_ARM] + self.joint_gain * delta + self.data.qfrc_bias[:N_ARM] / self.kp[:N_ARM]
        target[7:9] = 0.04 * float(np.clip(gripper, 0.0, 1.0))
        return np.clip((target - np.asarray(q_obs[:9])) / self.step_scale, -1.0, 1.0)

    def action(
        self,
        q_obs: np.ndarray,
        target_pos: np.ndarray,
        target_rot: np.ndarray,
        gripper: float,
        speed: float = 0.3,
        angular_speed: float = 1.2,
        posture_gain: float | None = None,
        rest_qpos: np.ndarray | None = None,
    ) -> np.ndarray:
        """
        One kitchen action towards a target pose.

        :param q_obs: the 9 robot joint readings of the latest observation (the env adds the action to them)
        :param target_pos: target end-effector position (m, world)
        :param target_rot: target end-effector orientation (3x3)
        :param gripper: finger opening in [0, 1] (1 = open)
        :param speed: largest end-effector speed (m/s)
        :param angular_speed: largest angular speed (rad/s)
        :param posture_gain: override of ``k_n`` for this step
        :param rest_qpos: override of ``q_rest`` for this step
        :return: action in [-1, 1]^9
        """
        q = self.data.qpos[:9].copy()
        err_p = np.asarray(target_pos, dtype=np.float64) - self.position
        err_r = self._rotation_error(target_rot)
        max_p, max_r = speed * self.dt, angular_speed * self.dt
        norm_p, norm_r = np.linalg.norm(err_p), np.linalg.norm(err_r)
        if norm_p > max_p:
            err_p *= max_p / norm_p
        if norm_r > max_r:
            err_r *= max_r / norm_r
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        jac = np.vstack([self._jacp[:, :N_ARM], self._jacr[:, :N_ARM]])
        err = np.concatenate([err_p, err_r])
        k_n = self.posture_gain if posture_gain is None else float(posture_gain)
        rest = self.rest_qpos if rest_qpos is None else np.clip(rest_qpos, self.joint_low + 0.05, self.joint_high - 0.05)
        active = np.ones(N_ARM, dtype=bool)
        for _ in range(3):
            # a joint at its limit and pushed further is taken out, so the others make up for it
            jac_a = jac * active
            jjt = jac_a @ jac_a.T + (self.damping**2) * np.eye(6)
            jac_pinv = jac_a.T @ np.linalg.solve(jjt, np.eye(6))
            # posture first, then the task error it leaves (a damped null-space projector would leak the posture
            # pull into the hand's position: a steady offset of several mm)
            dq_rest = active * (k_n * (rest - q[:N_ARM]))
            dq = dq_rest + jac_pinv @ (err - jac_a @ dq_rest)
            q_next = q[:N_ARM] + dq
            blocked = ((q_next < self.joint_low + 0.02) & (dq < 0)) | ((q_next > self.joint_high - 0.02) & (dq > 0))
            if not np.any(blocked & active):
                break
            active &= ~blocked
        target = np.empty(9)
        target[:N_ARM] = q[:N_ARM] + self.joint_gain * dq
        # stay inside the joint limits (joint 2 starts just past its own)
        target[:N_ARM] = np.clip(target[:N_ARM], self.joint_low, self.joint_high)
        target[:N_ARM] += self.data.qfrc_bias[:N_ARM] / self.kp[:N_ARM]
        target[7:9] = 0.04 * float(np.clip(gripper, 0.0, 1.0))
        return np.clip((target - np.asarray(q_obs[:9])) / self.step_scale, -1.0, 1.0)
