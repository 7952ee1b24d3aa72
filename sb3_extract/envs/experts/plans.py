"""Waypoint plans for the seven kitchen subtasks, relative to the handle sites of the model.

A plan is a list of :class:`Waypoint`; each waypoint gives the end-effector pose as a function of the current
simulator state (so articulation follows the door or knob as it moves: the target is always a little ahead of the
joint's present angle), a gripper opening, a speed and the condition to move on. Randomisation (offsets, speeds,
goal overshoot) comes from :class:`PlanParams`, drawn once per skill.

Finger geometry used below: the pads span -0.014..+0.046 m along the approach axis from the ``end_effector``
site, so a bar grasped ``GRASP_DEPTH`` ahead of the site sits between the pads.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np

from sb3_extract.envs.experts.controller import gripper_rotation, rot_x, rot_y, rot_z

GRASP_DEPTH = 0.025
KNOB_DEPTH = 0.036
KNOB_LEAD = 0.6
#: tilt (rad, + up) of the gripper when grasping each knob; level worked best for both (tried -0.2..0.1)
KNOB_PITCH = {"knob2_site": 0.0, "knob4_site": 0.0}
#: knob angles (rad) well inside the completion threshold (goals -0.88 / -0.92, done within 0.3) and the knob speed
#: (rad/s) below which a done knob counts as no longer turning
KNOB_DONE = {"knob2_site": -0.65, "knob4_site": -0.68}
KNOB_STILL = 0.1
#: largest joint-7 step (rad) of the knob turns: turned faster, the top knob's bar slips in the fingers
KNOB_TURN_STEP = {"knob2_site": 0.15, "knob4_site": 0.1}
KETTLE_POSTURE_GAIN = 0.2
#: pre-grasp stand-off along the approach axis (m)
STANDOFF = 0.12
#: how close (m) the hand must be to the grasp point before the fingers close (an off-centre bar slips)
APPROACH_TOL = 0.007
#: the grasp approach also ends when the hand settles within this distance (m) of the grasp point: the fingers touch
#: the handle (kettle: 8 mm, knobs: 2-6 cm short of the nominal point; the grasps hold)
APPROACH_SETTLE = 0.06
#: orientation tolerance (rad) of the stand-off point before the top knob (bottom knob: the default)
PRE_ROT_TOL = {"knob4_site": 0.05}
#: a settled phase's pose error shrinks by less than this (m) per step
SETTLE_RATE = 0.0005
#: end-effector speeds (m/s): free moves between objects run at the action limit anyway; these are the contact phases
#: (grasp approach, pulls and pushes, kettle carry), close to what the arm does without losing its grip; the kettle's
#: precise slide onto its handle stays slow (faster, 6 % of grasps from the start posture failed with action noise)
APPROACH_SPEED = 0.45
KETTLE_APPROACH_SPEED = 0.15
PULL_SPEED = 0.45
CARRY_SPEED = 0.55
RETREAT_SPEED = 0.6
#: action smoothing of the kettle and light-switch plans (see ``Waypoint.smoothing``): their paths pass within
#: millimetres of the handle and the lever
PRECISE_SMOOTHING = 0.5

PoseFn = Callable[[Any], tuple[np.ndarray, np.ndarray]]


@dataclass
class Waypoint:
    """
    One phase of a plan.

    :param name: label (for debugging and tests)
    :param pose: ``data -> (position, rotation)`` target of the end effector, evaluated every step
    :param gripper: finger opening in [0, 1]
    :param speed: largest end-effector speed (m/s)
    :param tol: position tolerance (m) to finish the phase (with orientation within ``10 * tol`` rad)
    :param max_steps: the phase ends after this many steps in any case
    :param min_steps: the phase lasts at least this many steps (gripper closing)
    :param until: optional ``data -> bool``; when given, the phase ends when it is true (not on reaching the pose)
    :param angular_speed: largest angular speed (rad/s)
    :param posture: null-space posture gain for this phase (``None``: the controller's)
    :param rest: null-space rest posture (7 joint angles) for this phase (``None``: the controller's)
    :param noise_scale: scale of the expert's action noise in this phase (small where the clearance is small)
    :param joint_target: if given, the phase moves the arm in joint space to these 7 angles, or to
        ``joint_target(data)`` (``pose`` is ignored)
    :param ramp: accelerate over this many steps and slow down near the target (a carried kettle swings on its handle)
    :param settle: a pose phase also ends once the hand has settled within this distance (m) of its target, its pose
        error shrinking by less than :data:`SETTLE_RATE` per step: blocked by contact (fingers on a handle, a kettle on
        a grate), the hand gets no closer, and waiting for the timeout only adds still frames. 0: off
    :param smoothing: the expert's action smoothing in this phase (``None``: the expert's own)
    :param joint_step: largest joint change per step (rad) of a ``joint_target`` phase
    :param rot_tol: orientation tolerance (rad) to finish the phase (``None``: ``10 * tol``)
    """

    name: str
    pose: PoseFn
    gripper: float
    speed: float
    tol: float = 0.01
    max_steps: int = 40
    min_steps: int = 0
    until: Callable[[Any], bool] | None = None
    angular_speed: float = 1.5
    ramp: int = 0
    posture: float | None = None
    rest: np.ndarray | None = None
    joint_target: np.ndarray | Callable[[Any], np.ndarray] | None = None
    noise_scale: float = 1.0
    settle: float = 0.0
    smoothing: float | None = None
    joint_step: float = 0.15
    rot_tol: float | None = None


@dataclass
class PlanParams:
    """
    Random variation of one skill execution (all zero / one: the nominal plan).

    ``retreat_turn`` (roll, pitch, yaw about the world x, y, z axes, rad) turns the hand while it backs off at the end
    of the plan, so the next subtask starts from a hand orientation the plan itself would not leave.
    """

    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    speed_scale: float = 1.0
    goal_scale: float = 1.0
    standoff: float = STANDOFF
    retreat_turn: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def sample(cls, rng: np.random.Generator, scale: float = 1.0, retreat_turn: float = 0.0) -> PlanParams:
        """
        :param rng: random generator
        :param scale: 0 for the nominal plan, 1 for the dataset's variation
        :param retreat_turn: largest turn (rad) of the hand about each world axis while it retreats, drawn uniformly
            (0: the hand keeps its orientation, and no random number is drawn for it, so the plans stay as before)
        """
        params = cls(
            offset=rng.uniform(-1.0, 1.0, 3) * np.array([0.004, 0.004, 0.006]) * scale,
            speed_scale=float(np.exp(rng.uniform(-0.3, 0.3) * scale)),
            goal_scale=float(1.0 + rng.uniform(0.0, 0.15) * scale),
            standoff=STANDOFF + float(rng.uniform(-0.03, 0.03) * scale),
        )
        if retreat_turn < 0:
            raise ValueError(f"retreat_turn must be >= 0 (rad), got {retreat_turn}")
        if retreat_turn > 0:
            params.retreat_turn = rng.uniform(-retreat_turn, retreat_turn, 3)
        return params


def _site(data: Any, name: str) -> np.ndarray:
    return data.site(name).xpos.copy()


def _fixed(pos: np.ndarray, rot: np.ndarray) -> PoseFn:
    pos, rot = np.array(pos, dtype=np.float64), np.array(rot, dtype=np.float64)
    return lambda data: (pos, rot)


def _joint_anchor(model: Any, data: Any, joint: str) -> np.ndarray:
    return data.xanchor[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)].copy()


def _approach(
    model: Any,
    data: Any,
    handle: np.ndarray,
    rot: np.ndarray,
    p: PlanParams,
    gripper: float,
    shift: np.ndarray | None = None,
    depth: float = GRASP_DEPTH,
    pre_tol: float = 0.03,
    approach_speed: float = APPROACH_SPEED,
    precise: bool = False,
) -> list[Waypoint]:
    # stand off on the approach axis, then slide in so that the handle sits between the pads
    axis = rot[:, 2]
    shift = np.zeros(3) if shift is None else shift
    grasp = handle - depth * axis + p.offset + shift
    pre = handle - p.standoff * axis + p.offset + shift
    s = p.speed_scale
    return [
        # the stand-off point is only a via point: loose tolerance
        Waypoint("pre", _fixed(pre, rot), gripper=gripper, speed=0.8 * s, tol=pre_tol, max_steps=45, angular_speed=2.5 * s),
        Waypoint(
            "approach",
            _fixed(grasp, rot),
            gripper=gripper,
            speed=approach_speed * s,
            tol=APPROACH_TOL,
            max_steps=25,
            settle=APPROACH_SETTLE,
            noise_scale=0.2 if precise else 1.0,
        ),
    ]


def _retreat(
    data: Any, site_id: int, distance: float, speed: float, lift: float = 0.0, turn: np.ndarray | None = None
) -> Waypoint:
    # back off along the approach axis from wherever the hand is when this phase starts, turned by `turn`
    # (PlanParams.retreat_turn) about the world axes
    state: dict[str, np.ndarray] = {}
    roll, pitch, yaw = np.zeros(3) if turn is None else np.asarray(turn, dtype=np.float64)

    def pose(d: Any) -> tuple[np.ndarray, np.ndarray]:
        if "pos" not in state:
            here = d.site_xpos[site_id].copy()
            axis = d.site_xmat[site_id].reshape(3, 3)[:, 2].copy()
            state["pos"] = here - distance * axis + np.array([0.0, 0.0, lift])
            state["rot"] = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll) @ d.site_xmat[site_id].reshape(3, 3)
        return state["pos"], state["rot"]

    return Waypoint("retreat", pose, gripper=1.0, speed=speed, tol=0.02, max_steps=20, settle=0.04)


def _door_plan(
    model: Any,
    data: Any,
    p: PlanParams,
    site: str,
    joint: str,
    qadr: int,
    direction: float,
    goal: float,
    ee_site: int,
    yaw0: float,
    outward: np.ndarray,
    yaw_gain: float = 1.0,
    pitch: float = 0.0,
    lead: float = 0.3,
    pull_speed: float = PULL_SPEED,
) -> list[Waypoint]:
    """
    Grasp a vertical door handle from the side, the fingers either side of the bar along the door's normal (so the
    pull is held by the fingers' shape, not by friction), and follow its arc about the hinge, the wrist turning with the
    door (``yaw = yaw0 + angle``), until the door angle passes ``goal``.
    """
    angle0 = float(data.qpos[qadr])
    rot0 = gripper_rotation(yaw=yaw0 + yaw_gain * angle0, pitch=pitch)
    # no jitter across the fingers: a bar held off-centre pushes one finger open and slips as the wrist turns
    p = replace(p, offset=p.offset * np.array([0.0, 1.0, 1.0]))
    handle0 = _site(data, site)
    # the fingers straddle the bar 1 cm off-centre, away from the door, so the inner pad clears the door face
    shift0 = rot_z(angle0) @ (0.01 * np.asarray(outward, dtype=np.float64))
    plan = _approach(model, data, handle0, rot0, p, gripper=1.0, shift=shift0)
    plan.append(Waypoint("grasp", plan[-1].pose, gripper=0.0, speed=0.1, tol=1.0, max_steps=5, min_steps=5))
    anchor = _joint_anchor(model, data, joint)
    # overshoot the goal a little, but stay inside the joint's range
    low, high = model.jnt_range[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)]
    target = float(np.clip(goal * p.goal_scale, low + 0.07, high - 0.07))

    def pull(d: Any) -> tuple[np.ndarray, np.ndarray]:
        angle = float(d.qpos[qadr])
        ahead = angle + direction * lead
        ahead = min(ahead, target) if direction > 0 else max(ahead, target)
        turn = rot_z(ahead - angle)
        handle = anchor + turn @ (_site(d, site) - anchor)
        # the bar is round: the wrist may turn about it at its own rate (yaw_gain) to stay within reach
        rot = gripper_rotation(yaw=yaw0 + yaw_gain * ahead, pitch=pitch)
        return handle - GRASP_DEPTH * rot[:, 2] + p.offset + rot_z(ahead - angle0) @ shift0, rot

    def opened(d: Any) -> bool:
        angle = float(d.qpos[qadr])
        return angle >= target - 0.03 if direction > 0 else angle <= target + 0.03

    plan.append(Waypoint("pull", pull, gripper=0.0, speed=pull_speed * p.speed_scale, max_steps=70, until=opened))
    plan.append(Waypoint("release", _hold_here(ee_site), gripper=1.0, speed=0.1, tol=1.0, max_steps=4, min_steps=4))
    plan.append(_retreat(data, ee_site, 0.12, RETREAT_SPEED * p.speed_scale, turn=p.retreat_turn))
    return plan


def _hold_here(site_id: int) -> PoseFn:
    state: dict[str, np.ndarray] = {}

    def pose(d: Any) -> tuple[np.ndarray, np.ndarray]:
        if "pos" not in state:
            state["pos"] = d.site_xpos[site_id].copy()
            state["rot"] = d.site_xmat[site_id].reshape(3, 3).copy()
        return state["pos"], state["rot"]

    return pose


def plan_microwave(model: Any, data: Any, p: PlanParams, ee_site: int) -> list[Waypoint]:
    """Grasp the microwave handle and swing the door open (hinge angle to -0.75 and beyond)."""
    # approach from the door's free edge, pointing at the hinge (the door face is turned 0.3 rad in the model)
    return _door_plan(
        model, data, p, "microhandle_site", "microwave", 22, -1.0, -0.8, ee_site, yaw0=0.0, outward=np.zeros(3), yaw_gain=-0.9
    )


def plan_hinge_cabinet(model: Any, data: Any, p: PlanParams, ee_site: int) -> list[Waypoint]:
    """Grasp the right door handle of the hinge cabinet and swing it open (angle to 1.45)."""
    # the hand keeps pointing at the cabinet while the door turns about the grasped bar (turning with it runs into
    # joint 1's speed limit)
    return _door_plan(
        model,
        data,
        p,
        "hinge_site2",
        "right_hinge_cabinet",
        21,
        1.0,
        1.4,
        ee_site,
        yaw0=0.0,
        outward=np.zeros(3),
        yaw_gain=0.0,
    )


def plan_slide_cabinet(model: Any, data: Any, p: PlanParams, ee_site: int) -> list[Waypoint]:
    """Grasp the slide cabinet's handle and pull it to the right (+x) by about 0.3 m."""
    rot = gripper_rotation()
    handle0 = _site(data, "slide_site")
    plan = _approach(model, data, handle0, rot, p, gripper=1.0)
    plan.append(Waypoint("grasp", plan[-1].pose, gripper=0.0, speed=0.1, tol=1.0, max_steps=5, min_steps=5))
    target = 0.3 * p.goal_scale

    def pull(d: Any) -> tuple[np.ndarray, np.ndarray]:
        ahead = min(float(d.qpos[19]) + 0.12, target)
        handle = _site(d, "slide_site") + np.array([ahead - float(d.qpos[19]), 0.0, 0.0])
        return handle - GRASP_DEPTH * rot[:, 2] + p.offset, rot

    plan.append(
        Waypoint(
            "pull",
            pull,
            gripper=0.0,
            speed=PULL_SPEED * p.speed_scale,
            max_steps=50,
            until=lambda d: d.qpos[19] >= target - 0.02,
        )
    )
    plan.append(Waypoint("release", _hold_here(ee_site), gripper=1.0, speed=0.1, tol=1.0, max_steps=4, min_steps=4))
    plan.append(_retreat(data, ee_site, 0.12, RETREAT_SPEED * p.speed_scale, turn=p.retreat_turn))
    return plan


def _knob_plan(model: Any, data: Any, p: PlanParams, site: str, qadr: int, ee_site: int) -> list[Waypoint]:
    """
    Grasp a burner knob's bar and turn it (knob angle towards -0.9) with joint 7 alone: its axis is the gripper's
    approach axis, which points along the knob's axis, so the hand turns in place. (A Cartesian roll spreads the turn
    over joints 5 and 6, and joint 6 sits near its limit in front of the knobs.)
    """
    angle0 = float(data.qpos[qadr])
    # the bar turns with the knob: grasp it at its present angle (a retry after a partial turn)
    rot0 = gripper_rotation(roll=-angle0, pitch=KNOB_PITCH[site])
    knob = _site(data, site)
    # the knob's base disc is 2 cm behind the site: hold the bar a little further out than other handles
    depth = KNOB_DEPTH
    plan = _approach(model, data, knob, rot0, p, gripper=1.0, depth=depth)
    # top knob: the hand turned to the bar's angle before it moves in (a hand still turning runs its fingers into the
    # knob and grasps the bar off-centre, which then slips)
    plan[0].rot_tol = PRE_ROT_TOL.get(site)
    plan.append(Waypoint("grasp", plan[-1].pose, gripper=0.0, speed=0.1, tol=1.0, max_steps=5, min_steps=5))
    # the goal is -0.88 (bottom) / -0.92 (top) and counts from about 0.3 less
    target = max(-0.8 * p.goal_scale, -0.95)
    start: dict[str, np.ndarray] = {}

    def turn(d: Any) -> np.ndarray:
        if "q" not in start:
            start["q"] = d.qpos[:7].copy()
        # a negative knob angle is a positive turn of joint 7 (the knob's axis is world -y, the approach axis +y)
        ahead = max(float(d.qpos[qadr]) - KNOB_LEAD, target)
        q = start["q"].copy()
        q[6] += angle0 - ahead
        return q

    def turned(d: Any) -> bool:
        # at the goal, or done and no longer turning (joint 7 at its limit, or the bar slipping in the fingers)
        angle = float(d.qpos[qadr])
        return angle <= target + 0.03 or (angle <= KNOB_DONE[site] and abs(float(d.qvel[qadr])) < KNOB_STILL)

    plan.append(
        Waypoint(
            "turn",
            plan[-1].pose,
            gripper=0.0,
            speed=0.0,
            max_steps=30,
            joint_target=turn,
            until=turned,
            joint_step=KNOB_TURN_STEP[site],
        )
    )
    plan.append(Waypoint("release", _hold_here(ee_site), gripper=1.0, speed=0.1, tol=1.0, max_steps=4, min_steps=4))
    plan.append(_retreat(data, ee_site, 0.12, RETREAT_SPEED * p.speed_scale, turn=p.retreat_turn))
    return plan


def plan_bottom_burner(model: Any, data: Any, p: PlanParams, ee_site: int) -> list[Waypoint]:
    """Turn knob 2 (the bottom burner of the task)."""
    return _knob_plan(model, data, p, "knob2_site", 11, ee_site)


def plan_top_burner(model: Any, data: Any, p: PlanParams, ee_site: int) -> list[Waypoint]:
    """Turn knob 4 (the top burner of the task)."""
    return _knob_plan(model, data, p, "knob4_site", 15, ee_site)


def plan_light_switch(model: Any, data: Any, p: PlanParams, ee_site: int) -> list[Waypoint]:
    """Push the light switch lever to the left (-x) with the side of the closed fingers."""
    rot = gripper_rotation()
    lever = _site(data, "light_site")
    start = lever + np.array([0.045, -0.03, 0.0]) + p.offset
    pre = start + np.array([0.0, -p.standoff, 0.0])
    end = lever + np.array([-0.12 * p.goal_scale, -0.03, 0.0]) + p.offset
    s = p.speed_scale
    plan = [
        # lined up in front of the lever (a hand turned more than 0.15 rad catches the lever's housing on the way in)
        Waypoint("pre", _fixed(pre, rot), gripper=0.0, speed=0.8 * s, tol=0.015, max_steps=45, angular_speed=2.5 * s),
        Waypoint(
            "approach",
            _fixed(start, rot),
            gripper=0.0,
            speed=APPROACH_SPEED * s,
            tol=0.007,
            max_steps=25,
            settle=APPROACH_SETTLE,
        ),
        Waypoint(
            "push",
            _fixed(end, rot),
            gripper=0.0,
            speed=PULL_SPEED * s,
            tol=0.01,
            max_steps=35,
            until=lambda d: d.qpos[17] <= -0.62,
        ),
        _retreat(data, ee_site, 0.12, RETREAT_SPEED * s, turn=p.retreat_turn),
    ]
    for wp in plan[:3]:
        wp.smoothing = PRECISE_SMOOTHING
    return plan


def plan_kettle(model: Any, data: Any, p: PlanParams, ee_site: int, rng: np.random.Generator | None = None) -> list[Waypoint]:
    """
    Grasp the kettle's handle with the fingers vertical (wrist rolled by -90 degrees), lift it, carry it to the top left
    burner and put it down.
    """
    rot = gripper_rotation(roll=-np.pi / 2)
    handle = _site(data, "kettle_site")
    # no vertical jitter of the grasp point here (see below)
    p = replace(p, offset=p.offset * np.array([1.0, 1.0, 0.0]))
    # line up precisely before sliding in: the open fingertips clear the handle by 8 mm above and below
    # (the upper finger also sags 3 mm under gravity, hence the grasp point 2 mm above the bar's axis), slowly and with
    # little action noise
    handle = handle + np.array([0.0, 0.0, 0.002])
    plan = _approach(
        model, data, handle, rot, p, gripper=1.0, pre_tol=0.005, approach_speed=KETTLE_APPROACH_SPEED, precise=True
    )
    plan.append(Waypoint("grasp", plan[-1].pose, gripper=0.0, speed=0.1, tol=1.0, max_steps=7, min_steps=7))
    # where the kettle body goes (goal -0.23, 0.75) and the handle's offset from the body
    body = data.body("kettle").xpos.copy()
    grasp = handle - GRASP_DEPTH * rot[:, 2] + p.offset
    grip_offset = grasp - body
    jitter = np.zeros(2) if rng is None else rng.uniform(-1.0, 1.0, 2) * np.array([0.02, 0.04])
    goal_body = np.array([-0.23 + jitter[0], 0.64 + jitter[1], body[2]])
    lift = np.array([0.0, 0.0, 0.07])
    s = p.speed_scale
    plan += [
        Waypoint("lift", _fixed(grasp + lift, rot), gripper=0.0, speed=0.4 * s, tol=0.015, max_steps=20, settle=0.03),
        Waypoint(
            "carry",
            _fixed(goal_body + grip_offset + lift, rot),
            gripper=0.0,
            speed=CARRY_SPEED * s,
            tol=0.015,
            max_steps=40,
            ramp=6,
            settle=0.04,
        ),
        Waypoint(
            "place",
            _fixed(goal_body + grip_offset + np.array([0.0, 0.0, 0.005]), rot),
            gripper=0.0,
            speed=0.25,
            tol=0.008,
            max_steps=20,
            settle=0.02,
        ),
        Waypoint("release", _hold_here(ee_site), gripper=1.0, speed=0.1, tol=1.0, max_steps=5, min_steps=5),
        _retreat(data, ee_site, 0.12, RETREAT_SPEED * s, lift=0.03, turn=p.retreat_turn),
    ]
    # carrying with the wrist rolled drifts towards joint 2's limit: hold the posture more firmly
    # and smooth less: a lagging hand misses the precise line-up and lets the carried kettle swing
    for wp in plan:
        wp.posture = KETTLE_POSTURE_GAIN
        wp.smoothing = PRECISE_SMOOTHING
    return plan


#: arm postures (7 joints) the null space pulls towards for each subtask: where the nominal plan grasps from the kitchen's
#: start, with headroom on joint 7, which turns the knob. Reached in another posture (after the kettle or the microwave)
#: the knob slips in the fingers mid-turn. The other subtasks do best with the controller's default posture.
REST_POSTURES: dict[str, np.ndarray] = {
    "bottom burner": np.array([-1.36, -1.23, 1.5, -2.28, 0.0, 1.9, 1.0]),
    "top burner": np.array([-1.28, -0.92, 1.38, -2.23, 0.0, 1.9, 0.8]),
}
#: arm postures in front of the knobs (the nominal plan's stand-off point): the knob plans start with a joint-space
#: move there, which also undoes a flipped wrist (joint 5 near -2.4 after the kettle) that leaves joint 7 no range
PRE_POSTURES: dict[str, np.ndarray] = {
    "bottom burner": np.array([-1.06, -1.23, 1.42, -2.56, 0.06, 2.0, 1.15]),
    "top burner": np.array([-0.92, -0.98, 1.21, -2.53, 0.04, 1.99, 0.85]),
}
#: joint 5 farther than this (rad) from the knob's stand-off posture means a flipped wrist
WRIST_FLIP_THRESHOLD = 1.0
#: posture gain while moving to a handle (``pre`` / ``approach``)
APPROACH_POSTURE_GAIN = 0.3
#: a plan that begins with the hand this close (m) to a handle first backs it off (``clear``, a retreat): its first
#: move (the knobs' joint-space unwind, a straight line to the next stand-off) would otherwise sweep what the hand has
#: just let go (from beside the put-down kettle, the burner plan moved the kettle 0.35 m on average and turned the
#: knob in 0.44 of tries; cleared first, 0.97). The plans' own retreats end 12 cm or more from every handle, so only a
#: cut retreat (``KitchenExpert(short_retreats=...)``) or a state left by another controller starts with it
CLEAR_RADIUS = 0.08
#: fingers this far apart (m, joints 7 + 8) or more are open: the kettle's handle holds them at 0.065-0.071, open they
#: stand at 0.076-0.078. A ``clear`` that starts with them closed lets go first
OPEN_FINGERS = 0.074
#: the handle sites of the seven subtasks' objects
HANDLE_SITES = ("microhandle_site", "kettle_site", "knob2_site", "knob4_site", "light_site", "slide_site", "hinge_site2")


def _with_posture(task: str, plan: list[Waypoint], data: Any) -> list[Waypoint]:
    if task not in REST_POSTURES:
        return plan
    if task in PRE_POSTURES and abs(float(data.qpos[4]) - PRE_POSTURES[task][4]) > WRIST_FLIP_THRESHOLD:
        plan.insert(
            0,
            Waypoint(
                "unwind",
                plan[0].pose,
                gripper=plan[0].gripper,
                speed=0.0,
                tol=0.1,
                max_steps=30,
                joint_target=PRE_POSTURES[task],
            ),
        )
    for wp in plan:
        wp.rest = REST_POSTURES[task]
        if wp.posture is None and wp.name in ("pre", "approach"):
            wp.posture = APPROACH_POSTURE_GAIN
    return plan


def _cleared(plan: list[Waypoint], data: Any, p: PlanParams, ee_site: int) -> list[Waypoint]:
    here = data.site_xpos[ee_site]
    if min(float(np.linalg.norm(here - _site(data, site))) for site in HANDLE_SITES) >= CLEAR_RADIUS:
        return plan
    clear = _retreat(data, ee_site, STANDOFF, RETREAT_SPEED * p.speed_scale, lift=0.03)
    clear.name = "clear"
    if float(data.qpos[7] + data.qpos[8]) < OPEN_FINGERS:  # still holding what it moved: let go, then back off
        let_go = Waypoint("let go", _hold_here(ee_site), gripper=1.0, speed=0.1, tol=1.0, max_steps=5, min_steps=5)
        return [let_go, clear, *plan]
    return [clear, *plan]


def make_plan(
    task: str, model: Any, data: Any, p: PlanParams, ee_site: int, rng: np.random.Generator | None = None
) -> list[Waypoint]:
    """
    The waypoint plan of one subtask from the current simulator state (led by a ``clear`` phase that backs the hand
    off when it starts within :data:`CLEAR_RADIUS` of a handle).

    :param task: subtask name
    :param model: ``mujoco.MjModel``
    :param data: ``mujoco.MjData``
    :param p: plan randomisation
    :param ee_site: end-effector site id
    :param rng: random generator for the kettle's drop point (``None``: nominal)
    :return: list of waypoints
    """
    if task == "kettle":
        plan = _with_posture(task, plan_kettle(model, data, p, ee_site, rng=rng), data)
    else:
        plan = _with_posture(task, PLANNERS[task](model, data, p, ee_site), data)
    return _cleared(plan, data, p, ee_site)


PLANNERS: dict[str, Callable[..., list[Waypoint]]] = {
    "microwave": plan_microwave,
    "kettle": plan_kettle,
    "bottom burner": plan_bottom_burner,
    "top burner": plan_top_burner,
    "light switch": plan_light_switch,
    "slide cabinet": plan_slide_cabinet,
    "hinge cabinet": plan_hinge_cabinet,
}
