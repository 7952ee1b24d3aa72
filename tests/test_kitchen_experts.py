import numpy as np
import pytest

from sb3_extract.envs.experts import (
    ARM_PERTURBATION,
    KETTLE_PERTURBATION,
    CartesianController,
    KitchenExpert,
    gripper_rotation,
    perturb_start,
    run_expert,
)
from sb3_extract.envs.kitchen import ALL_SUBTASKS, KitchenTaskEnv


@pytest.mark.parametrize("task", ALL_SUBTASKS)
def test_each_subtask_succeeds_from_a_perturbed_start(task):
    env = KitchenTaskEnv(tasks=(task,), max_episode_steps=None)
    result = run_expert(env, (task,), seed=1, max_steps=200, perturb=True)
    assert result["success"], result
    assert result["return"] == 1.0


def test_two_subtask_chain():
    env = KitchenTaskEnv(tasks=("microwave", "light switch"), max_episode_steps=None)
    result = run_expert(env, ("microwave", "light switch"), seed=0, max_steps=300)
    assert result["success"] and result["return"] == 2.0


def test_perturb_start_within_bounds():
    env = KitchenTaskEnv()
    env.reset(seed=0)
    q0 = env.data.qpos.copy()
    obs = perturb_start(env, np.random.default_rng(0))
    dq = env.data.qpos - q0
    assert 0 < np.max(np.abs(dq[:7])) <= ARM_PERTURBATION + 1e-9
    assert 0 < np.max(np.abs(dq[23:25])) <= KETTLE_PERTURBATION + 1e-9
    # the observation is refreshed (up to the env's observation noise)
    np.testing.assert_allclose(obs[:7], env.data.qpos[:7], atol=0.02)


def test_expert_is_deterministic_given_its_rng():
    actions = []
    for _ in range(2):
        env = KitchenTaskEnv(tasks=("kettle",))
        env.reset(seed=3)
        rng = np.random.default_rng(3)
        perturb_start(env, rng)
        expert = KitchenExpert(env, ("kettle",), rng=rng, action_noise=0.05)
        run = []
        for _ in range(15):
            action = expert.act()
            env.step(action)
            run.append(action)
        actions.append(np.array(run))
    np.testing.assert_array_equal(actions[0], actions[1])
    assert np.all(np.abs(actions[0]) <= 1.0)


def test_cartesian_controller_reaches_a_pose():
    env = KitchenTaskEnv(max_episode_steps=None)
    obs, _ = env.reset(seed=0)
    ctrl = CartesianController(env.model, env.data, joint_limits=env.kitchen.robot_env.robot_pos_bound[:7])
    target = ctrl.position + np.array([0.05, 0.15, 0.1])
    rot = gripper_rotation(roll=-0.5)
    for _ in range(40):
        obs, *_ = env.step(ctrl.action(obs, target, rot, 1.0))
    pos_err, rot_err = ctrl.pose_error(target, rot)
    # gravity compensation keeps the static error at millimetres
    assert pos_err < 0.005 and rot_err < 0.02


def test_expert_rejects_other_envs():
    import gymnasium as gym

    with pytest.raises(ValueError):
        KitchenExpert(gym.make("CartPole-v1"), ("kettle",))


def _phase_log(tasks, seed, max_steps):
    # (task/phase, steps run, max_steps) of every phase the expert went through, and the subtasks done
    from sb3_extract.envs.kitchen import subtask_done

    env = KitchenTaskEnv(tasks=tasks, max_episode_steps=None)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    perturb_start(env, rng)
    expert = KitchenExpert(env, tasks, rng=rng, action_noise=0.0)
    log, current, done = [], None, set()
    for _ in range(max_steps):
        action = expert.act()
        if expert.finished:
            break
        wp = expert._plan[expert._phase]
        key = (expert.task_index, expert._attempts, expert._phase)
        if current is not None and key != current[0]:
            log.append(current[1])
        current = (key, (f"{tasks[expert.task_index]}/{wp.name}", expert._phase_steps, wp.max_steps))
        env.step(action)
        done |= {t for t in tasks if subtask_done(env.data.qpos, t)}
    return log, done


def test_target_order_at_human_pace():
    # the four target subtasks within the target task's 280 steps, no phase running into its step limit
    from sb3_extract.envs.kitchen import TARGET_TASKS

    log, done = _phase_log(TARGET_TASKS, 30001, 280)
    assert done == set(TARGET_TASKS)
    assert [name for name, n, limit in log if n >= limit and not name.endswith(("grasp", "release"))] == []


def test_blocked_approach_ends_when_the_hand_settles():
    # the fingers touch the kettle's handle about 8 mm short of the grasp point: the approach ends there, not at its
    # step limit
    log, _ = _phase_log(("kettle",), 30001, 60)
    name, steps, limit = next(entry for entry in log if entry[0] == "kettle/approach")
    assert steps < limit


def test_smoothing_damps_action_changes():
    changes = {}
    for smoothing in (0.0, 0.6):
        env = KitchenTaskEnv(tasks=("microwave",))
        env.reset(seed=2)
        expert = KitchenExpert(env, ("microwave",), rng=np.random.default_rng(2), smoothing=smoothing)
        actions = []
        for _ in range(50):
            actions.append(expert.act())
            env.step(actions[-1])
        changes[smoothing] = np.abs(np.diff(actions, axis=0)).mean()
    assert changes[0.6] < changes[0.0]
    with pytest.raises(ValueError, match="smoothing"):
        KitchenExpert(env, ("microwave",), smoothing=1.0)


def _retreat_turn_angle(retreat_turn):
    # how far (rad) the hand's orientation turned over the microwave's retreat, and how far it ended from the phase's
    # target orientation
    env = KitchenTaskEnv(tasks=("microwave",), max_episode_steps=None)
    env.reset(seed=4)
    expert = KitchenExpert(env, ("microwave",), rng=np.random.default_rng(4), retreat_turn=retreat_turn)

    start = target = None
    for _ in range(200):
        action = expert.act()
        in_retreat = not expert.finished and expert._plan[expert._phase].name == "retreat"
        if in_retreat and start is None:
            start = expert.controller.rotation
            target = expert._plan[expert._phase].pose(env.data)[1]
        if start is not None and not in_retreat:
            break
        env.step(action)
    assert start is not None, "the microwave plan never reached its retreat"
    here = expert.controller.position
    return expert.controller.pose_error(here, start)[1], expert.controller.pose_error(here, target)[1]


def test_retreat_turn_turns_the_hand_as_it_backs_off():
    kept, _ = _retreat_turn_angle(0.0)
    turned, left = _retreat_turn_angle(0.4)
    assert kept < 0.05
    # at most 0.4 rad about each world axis; the phase ends within its orientation tolerance (10 x 2 cm -> 0.2 rad)
    assert 0.1 < turned < 3 ** 0.5 * 0.4 + 0.2 and left < 0.2
    with pytest.raises(ValueError, match="retreat_turn"):
        KitchenExpert(KitchenTaskEnv(tasks=("microwave",)), ("microwave",), retreat_turn=-0.1)


def test_retreat_turn_zero_draws_the_plans_of_before():
    # the option draws its random numbers only when on: the default expert's plans (and data) stay as they were
    from sb3_extract.envs.experts import PlanParams

    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    plain, off = PlanParams.sample(rng_a), PlanParams.sample(rng_b, retreat_turn=0.0)
    assert rng_a.random() == rng_b.random()
    np.testing.assert_array_equal(plain.offset, off.offset)
    np.testing.assert_array_equal(off.retreat_turn, np.zeros(3))
    on = PlanParams.sample(np.random.default_rng(7), retreat_turn=0.3)
    np.testing.assert_array_equal(on.offset, plain.offset)
    assert np.all(np.abs(on.retreat_turn) <= 0.3) and np.any(on.retreat_turn != 0)
    with pytest.raises(ValueError, match="retreat_turn"):
        PlanParams.sample(np.random.default_rng(0), retreat_turn=-1.0)


def _kettle_done_by_a_cut_plan(**cut):
    # the kettle done by an expert whose plan is cut (KitchenExpert(short_retreats=1.0) or held_handovers=1.0): the
    # hand ends at the put-down kettle's handle; returns the env, the expert and the phases it ran
    env = KitchenTaskEnv(tasks=("kettle", "bottom burner"), max_episode_steps=None)
    env.reset(seed=2)
    expert = KitchenExpert(env, ("kettle",), rng=np.random.default_rng(2), **cut)
    phases = set()
    for _ in range(250):
        env.step(expert.act())
        phases.add(expert.current_phase)
        if expert.finished:
            break
    assert expert.finished and env.tasks_completed == 1
    return env, expert, phases


def _kettle_left_at_its_handle():
    # the kettle done by an expert that never retreats: the hand ends at the put-down kettle's handle, fingers open
    env, expert, phases = _kettle_done_by_a_cut_plan(short_retreats=1.0)
    assert "release" in phases and "retreat" not in phases
    return env, expert


def test_a_plan_begun_beside_a_handle_backs_off_first():
    from sb3_extract.envs.experts.plans import CLEAR_RADIUS, PlanParams, make_plan

    env, expert = _kettle_left_at_its_handle()
    site = expert.controller.site_id
    assert np.linalg.norm(env.data.site_xpos[site] - env.data.site("kettle_site").xpos) < CLEAR_RADIUS
    kettle = env.data.body("kettle").xpos.copy()
    names = [wp.name for wp in make_plan("bottom burner", env.model, env.data, PlanParams(), site)]
    assert names[0] == "clear" and "retreat" in names
    # cleared first, the burner's joint-space unwind does not sweep the kettle off its burner (measured without the
    # clear: 0.35 m on average, and the knob turned in 0.44 of tries)
    burner = KitchenExpert(env, ("bottom burner",), rng=np.random.default_rng(3), retries=0)
    for _ in range(150):
        env.step(burner.act())
        if burner.finished:
            break
    assert env.tasks_completed == 2
    assert np.linalg.norm(env.data.body("kettle").xpos - kettle) < 0.02
    # from the env's start (and after any full retreat) no handle is that close: the plans are as before
    env.reset(seed=2)
    assert make_plan("bottom burner", env.model, env.data, PlanParams(), site)[0].name != "clear"


def test_a_held_handover_lets_go_before_it_backs_off():
    # the kettle set down and still held (release and retreat cut): the next plan opens the fingers, then clears,
    # and the burner is done without moving the kettle
    from sb3_extract.envs.experts.plans import OPEN_FINGERS, PlanParams, make_plan

    env, expert, phases = _kettle_done_by_a_cut_plan(held_handovers=1.0)
    assert not phases & {"release", "retreat"}
    assert env.data.qpos[7] + env.data.qpos[8] < OPEN_FINGERS
    kettle = env.data.body("kettle").xpos.copy()
    names = [wp.name for wp in make_plan("bottom burner", env.model, env.data, PlanParams(), expert.controller.site_id)]
    assert names[:2] == ["let go", "clear"]
    burner = KitchenExpert(env, ("bottom burner",), rng=np.random.default_rng(3), retries=0)
    for _ in range(160):
        env.step(burner.act())
        if burner.finished:
            break
    assert env.tasks_completed == 2 and np.linalg.norm(env.data.body("kettle").xpos - kettle) < 0.02
    with pytest.raises(ValueError, match="held_handovers"):
        KitchenExpert(env, ("kettle",), short_retreats=0.6, held_handovers=0.5)


def test_handover_rates_may_be_given_per_subtask():
    # {"kettle": 1.0}: the kettle's plan is cut, the microwave's (0 by omission) keeps its retreat and draws nothing
    from sb3_extract.envs.experts.expert import handover_rates, rate_setting

    env = KitchenTaskEnv(tasks=("kettle", "microwave"), max_episode_steps=None)
    env.reset(seed=0)
    expert = KitchenExpert(env, ("kettle", "microwave"), rng=np.random.default_rng(5), held_handovers={"kettle": 1.0})
    expert.act()
    assert expert._plan[-1].name not in ("retreat", "release")
    assert expert.held_handovers["kettle"] == 1.0 and expert.held_handovers["microwave"] == 0.0
    env.reset(seed=0)
    microwave = KitchenExpert(env, ("microwave",), rng=np.random.default_rng(5), held_handovers={"kettle": 1.0})
    plain = KitchenExpert(env, ("microwave",), rng=np.random.default_rng(5))
    microwave.act()
    plain.act()
    assert microwave._plan[-1].name == "retreat" and microwave.rng.random() == plain.rng.random()
    # one number is every subtask's; the sum is checked per subtask
    short, held = handover_rates(0.5, {"kettle": 0.5})
    assert set(short.values()) == {0.5} and held["kettle"] == 0.5 and held["light switch"] == 0.0
    with pytest.raises(ValueError, match="unknown subtasks"):
        handover_rates(0.0, {"kettel": 0.25})
    with pytest.raises(ValueError, match="'kettle'"):
        handover_rates({"kettle": 0.6}, {"kettle": 0.5, "microwave": 0.5})
    with pytest.raises(ValueError, match="short_retreats"):
        handover_rates({"microwave": -0.1}, 0.0)
    assert rate_setting({"microwave": 0.1, "kettle": 0.25}) == {"kettle": 0.25, "microwave": 0.1}
    assert list(rate_setting({"microwave": 0.1, "kettle": 0.25})) == ["kettle", "microwave"]


def test_short_retreats_are_a_probability_drawn_only_when_on():
    env = KitchenTaskEnv(tasks=("microwave",), max_episode_steps=None)
    env.reset(seed=0)
    off = KitchenExpert(env, ("microwave",), rng=np.random.default_rng(5))
    off.act()
    plain = KitchenExpert(env, ("microwave",), rng=np.random.default_rng(5), short_retreats=0.0)
    plain.act()
    assert off.rng.random() == plain.rng.random() and off._plan[-1].name == "retreat"
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="short_retreats"):
            KitchenExpert(env, ("microwave",), short_retreats=bad)
