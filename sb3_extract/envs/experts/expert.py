"""The scripted kitchen expert: runs subtask plans one after another through the Cartesian controller."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sb3_extract.envs.experts.controller import CartesianController
from sb3_extract.envs.experts.plans import SETTLE_RATE, PlanParams, Waypoint, make_plan
from sb3_extract.envs.kitchen import ALL_SUBTASKS, KitchenTaskEnv, subtask_done, validate_tasks

#: arm joints perturbed at the start (+-rad) and kettle xy perturbation (+-m) used for robustness and variety
ARM_PERTURBATION = 0.1
KETTLE_PERTURBATION = 0.02
#: default weight of the previous action in the expert's action smoothing (see :class:`KitchenExpert`)
ACTION_SMOOTHING = 0.8

#: a probability for every subtask, or a mapping ``subtask -> probability`` (the subtasks it leaves out: 0)
SubtaskRate = float | Mapping[str, float]


def subtask_rates(value: SubtaskRate, name: str) -> dict[str, float]:
    """
    One probability per kitchen subtask, from one number for all of them or a mapping for some.

    :param value: a probability, or a mapping ``subtask -> probability`` (e.g. ``{"kettle": 0.25}``)
    :param name: the setting's name, for the error message
    :return: ``{subtask: probability}`` over :data:`~sb3_extract.envs.kitchen.ALL_SUBTASKS`
    :raises ValueError: for an unknown subtask or a probability outside [0, 1]
    """
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(ALL_SUBTASKS))
        if unknown:
            raise ValueError(f"{name} names unknown subtasks {unknown}; the kitchen's are {list(ALL_SUBTASKS)}")
        rates = {task: float(value.get(task, 0.0)) for task in ALL_SUBTASKS}
    else:
        rates = dict.fromkeys(ALL_SUBTASKS, float(value))
    for task, rate in rates.items():
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"{name} is a probability, in [0, 1]; got {rate} for {task!r}")
    return rates


def handover_rates(short_retreats: SubtaskRate, held_handovers: SubtaskRate) -> tuple[dict[str, float], dict[str, float]]:
    """
    The per-subtask probabilities of a cut retreat and of a held handover (see :class:`KitchenExpert`).

    :raises ValueError: for a bad probability or subtask, or a subtask whose two probabilities sum to more than 1
    """
    short, held = subtask_rates(short_retreats, "short_retreats"), subtask_rates(held_handovers, "held_handovers")
    for task in ALL_SUBTASKS:
        if short[task] + held[task] > 1.0:
            raise ValueError(f"held_handovers is a probability, in [0, 1 - short_retreats]; got {held[task]} with "
                             f"short_retreats {short[task]} for {task!r}")
    return short, held


def rate_setting(value: SubtaskRate) -> float | dict[str, float]:
    """A rate as data records it: a float, or a mapping with sorted keys (so that equal settings hash equal)."""
    if isinstance(value, Mapping):
        return {task: float(value[task]) for task in sorted(value)}
    return float(value)


def _kitchen_env(env: Any) -> KitchenTaskEnv:
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, KitchenTaskEnv):
        raise ValueError(f"The kitchen expert needs a KitchenTaskEnv (possibly wrapped), got {type(base).__name__}")
    return base


def perturb_start(
    env: Any, rng: np.random.Generator, arm: float = ARM_PERTURBATION, kettle: float = KETTLE_PERTURBATION
) -> Any:
    """
    Perturb the kitchen's (otherwise fixed) start: arm joints by ``U(-arm, arm)`` rad, the kettle's xy by
    ``U(-kettle, kettle)`` m, velocities zeroed. Call right after ``reset``.

    :param env: a :class:`KitchenTaskEnv`, possibly wrapped
    :param rng: random generator
    :param arm: arm joint perturbation (rad)
    :param kettle: kettle position perturbation (m)
    :return: the new observation of the unwrapped env
    """
    base = _kitchen_env(env)
    model, data = base.model, base.data
    qpos = data.qpos.copy()
    lo, hi = model.jnt_range[:7, 0], model.jnt_range[:7, 1]
    # the start posture is just past joint 2's limit: perturb, then keep inside the limits
    qpos[:7] = np.clip(qpos[:7] + rng.uniform(-arm, arm, 7), lo, hi)
    qpos[23:25] += rng.uniform(-kettle, kettle, 2)
    qvel = np.zeros_like(data.qvel)
    base.kitchen.robot_env.set_state(qpos, qvel)
    return base.observe()


class KitchenExpert:
    """
    Scripted demonstrator for a sequence of kitchen subtasks.

    Each subtask is a waypoint plan (:mod:`sb3_extract.envs.experts.plans`) followed by a 6-D damped-least-squares
    controller. A plan that ends without its subtask done is run again (up to ``retries`` times). Variation for datasets
    comes from random plan parameters (``variation``) and Gaussian action noise (``action_noise``).

    :param env: a :class:`KitchenTaskEnv`, possibly wrapped (the expert reads its simulator)
    :param tasks: subtasks to do, in order
    :param rng: random generator (``None``: a fixed seed 0)
    :param variation: scale of the plan randomisation (0: nominal plans)
    :param action_noise: standard deviation of the Gaussian noise added to actions (before clipping)
    :param retries: how many times a failed subtask plan is restarted
    :param retreat_turn: largest turn (rad) of the hand about each world axis while it backs off after a subtask
        (:class:`~sb3_extract.envs.experts.plans.PlanParams`): the next subtask then starts from varied hand
        orientations (0: off, the plans as before)
    :param short_retreats: probability that a subtask's plan ends without its retreat, the hand left at the handle it
        has let go: the next plan then begins there and backs off first (``plans.CLEAR_RADIUS``), so the data shows
        each subtask begun from where a controller that stops at the release leaves the arm (0: off, the plans and
        random draws as before). One number for every subtask or a mapping ``subtask -> probability``
    :param held_handovers: probability that a subtask's plan ends without its release and its retreat, the hand
        still holding what it has set down (a kettle, a knob, a handle): the next plan then lets go and backs off
        first. Drawn with ``short_retreats`` (one number per plan: below ``held_handovers`` both phases are cut, below
        their sum the retreat alone); their sum is at most 1 for each subtask. A number or a mapping, as
        ``short_retreats`` (``{"kettle": 0.25}``: the kettle's plans only)
    :param smoothing: weight ``beta`` of the previous action in an exponential smoothing of the actions,
        ``a_t = (1 - beta) a_t^{ctrl} + beta a_{t-1}``: at contact speeds the controller's output oscillates from step
        to step, and the smoothing damps that (0: off). It lags the controller by about ``beta / (1 - beta)`` steps
    """

    def __init__(
        self,
        env: Any,
        tasks: Sequence[str],
        rng: np.random.Generator | None = None,
        variation: float = 1.0,
        action_noise: float = 0.0,
        retries: int = 2,
        smoothing: float = ACTION_SMOOTHING,
        retreat_turn: float = 0.0,
        short_retreats: SubtaskRate = 0.0,
        held_handovers: SubtaskRate = 0.0,
    ) -> None:
        self.env = _kitchen_env(env)
        self.tasks = validate_tasks(tasks)
        self.rng = np.random.default_rng(0) if rng is None else rng
        self.variation = float(variation)
        self.action_noise = float(action_noise)
        self.retries = int(retries)
        if not 0.0 <= smoothing < 1.0:
            raise ValueError(f"smoothing must be in [0, 1), got {smoothing}")
        self.smoothing = float(smoothing)
        if retreat_turn < 0:
            raise ValueError(f"retreat_turn must be >= 0 (rad), got {retreat_turn}")
        self.retreat_turn = float(retreat_turn)
        self.short_retreats, self.held_handovers = handover_rates(short_retreats, held_handovers)
        self.controller = CartesianController(
            self.env.model, self.env.data, joint_limits=self.env.kitchen.robot_env.robot_pos_bound[:7]
        )
        self.reset()

    def reset(self) -> None:
        """Start again from the first subtask (call after the env's reset)."""
        self.task_index = 0
        self._plan: list[Waypoint] = []
        self._phase = 0
        self._phase_steps = 0
        self._last_error = np.inf
        self._attempts = 0
        self._last_action: np.ndarray | None = None
        self.finished = False

    @property
    def current_task(self) -> str | None:
        """The subtask being worked on (``None`` when all are done)."""
        return None if self.task_index >= len(self.tasks) else self.tasks[self.task_index]

    @property
    def current_phase(self) -> str:
        """Name of the active plan phase."""
        return self._plan[self._phase].name if self._phase < len(self._plan) else ""

    def _new_plan(self) -> None:
        task = self.tasks[self.task_index]
        params = PlanParams.sample(self.rng, self.variation, retreat_turn=self.retreat_turn)
        model, data, site = self.env.model, self.env.data, self.controller.site_id
        self._plan = make_plan(task, model, data, params, site, rng=self.rng if self.variation > 0 else None)
        # no draw when off for this subtask: the random stream (and so the data) of the plans without them
        short, held = self.short_retreats[task], self.held_handovers[task]
        if (short > 0 or held > 0) and self._plan[-1].name == "retreat":
            draw = self.rng.random()
            if draw < held and self._plan[-2].name == "release":
                self._plan = self._plan[:-2]
            elif draw < held + short:
                self._plan = self._plan[:-1]
        self._phase = 0
        self._phase_steps = 0
        self._last_error = np.inf

    def _phase_finished(self, wp: Waypoint, pos: np.ndarray, rot: np.ndarray) -> bool:
        if self._phase_steps >= wp.max_steps:
            return True
        if self._phase_steps < wp.min_steps:
            return False
        if wp.until is not None:
            return bool(wp.until(self.env.data))
        if wp.joint_target is not None:
            return float(np.max(np.abs(self.env.data.qpos[:7] - self._joint_target(wp)))) < wp.tol
        err_p, err_r = self.controller.pose_error(pos, rot)
        if err_p < wp.tol and err_r < (10 * wp.tol if wp.rot_tol is None else wp.rot_tol):
            return True
        # settled short of the target (see Waypoint.settle)
        previous, self._last_error = self._last_error, err_p
        return wp.settle > 0 and self._phase_steps >= 3 and err_p < wp.settle and previous - err_p < SETTLE_RATE

    def _advance_task(self) -> None:
        self.task_index += 1
        self._plan = []
        self._attempts = 0
        if self.task_index >= len(self.tasks):
            self.finished = True

    def act(self, observation: np.ndarray | None = None) -> np.ndarray:
        """
        The next action.

        :param observation: ignored (the expert reads the simulator; the env's latest joint reading is used)
        :return: action in [-1, 1]^9
        """
        action = self._smooth(self._act())
        self._last_action = action
        return action

    def _smooth(self, action: np.ndarray) -> np.ndarray:
        if self._last_action is None:
            return action
        beta = self.smoothing
        phase_smoothing = self._plan[self._phase].smoothing if not self.finished and self._phase < len(self._plan) else None
        if phase_smoothing is not None:
            beta = float(phase_smoothing)
        return (1.0 - beta) * action + beta * self._last_action

    def _act(self) -> np.ndarray:
        data = self.env.data
        while True:
            if self.finished:
                # everything done: hold still with the fingers open
                pos, rot = self.controller.position, self.controller.rotation
                return self.controller.action(self.env.state_observation, pos, rot, 1.0)
            if not self._plan:
                self._new_plan()
            if self._phase >= len(self._plan):
                if subtask_done(data.qpos, self.tasks[self.task_index]) or self._attempts >= self.retries:
                    self._advance_task()
                else:
                    self._attempts += 1
                    self._plan = []
                continue
            wp = self._plan[self._phase]
            pos, rot = wp.pose(data)
            if self._phase_finished(wp, pos, rot):
                self._phase += 1
                self._phase_steps = 0
                self._last_error = np.inf
                continue
            break
        self._phase_steps += 1
        if wp.joint_target is not None:
            action = self.controller.joint_action(
                self.env.state_observation, self._joint_target(wp), wp.gripper, max_step=wp.joint_step
            )
            return self._noisy(action, wp.noise_scale)
        speed = wp.speed
        if wp.ramp > 0:
            # trapezoid-like profile: ramp up over `ramp` steps, slow down within ~ramp/2 steps of the target
            distance = float(np.linalg.norm(pos - self.controller.position))
            speed = min(speed * self._phase_steps / wp.ramp, max(distance / (0.5 * wp.ramp * self.controller.dt), 0.05))
        action = self.controller.action(
            self.env.state_observation,
            pos,
            rot,
            wp.gripper,
            speed=speed,
            angular_speed=wp.angular_speed,
            posture_gain=wp.posture,
            rest_qpos=wp.rest,
        )
        return self._noisy(action, wp.noise_scale)

    def _joint_target(self, wp: Waypoint) -> np.ndarray:
        target = wp.joint_target
        return np.asarray(target(self.env.data) if callable(target) else target)

    def _noisy(self, action: np.ndarray, scale: float = 1.0) -> np.ndarray:
        if self.action_noise > 0 and scale > 0:
            action = np.clip(action + self.rng.normal(0.0, self.action_noise * scale, action.shape), -1.0, 1.0)
        return action


def run_expert(
    env: Any,
    tasks: Sequence[str],
    seed: int,
    max_steps: int = 280,
    perturb: bool = True,
    variation: float = 1.0,
    action_noise: float = 0.0,
) -> dict[str, Any]:
    """
    Roll out the expert on ``tasks`` once.

    :param env: a :class:`KitchenTaskEnv` (its own ``tasks`` define the reward)
    :param tasks: the order the expert follows
    :param seed: seeds the env's reset, the start perturbation and the expert
    :param max_steps: step budget
    :param perturb: apply :func:`perturb_start`
    :param variation: plan randomisation scale
    :param action_noise: Gaussian action noise
    :return: ``{"return", "steps", "done": [subtasks done at the end], "success": all of tasks done}``
    """
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    if perturb:
        perturb_start(env, rng)
    base = _kitchen_env(env)
    expert = KitchenExpert(env, tasks, rng=rng, variation=variation, action_noise=action_noise)
    total, steps = 0.0, 0
    first_done: dict[str, int] = {}
    for steps in range(1, max_steps + 1):
        _, reward, terminated, truncated, _ = env.step(expert.act())
        total += float(reward)
        for t in tasks:
            # completion is latched, as in gymnasium-robotics (remove_task_when_completed)
            if t not in first_done and subtask_done(base.data.qpos, t):
                first_done[t] = steps
        if expert.finished or terminated or truncated:
            break
    done = [t for t in tasks if t in first_done]
    in_order = all(first_done[a] <= first_done[b] for a, b in zip(done, done[1:], strict=False))
    return {"return": total, "steps": steps, "done": done, "success": len(done) == len(tasks) and in_order}
