"""The kitchen benchmark harness (benchmarks/run.py): end to end on a tiny budget, resume, report maths."""

from __future__ import annotations

import csv
import importlib.util
import itertools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "benchmarks" / "run.py"

TINY_CONFIG = """
dataset: {episodes: 3, seed: 0, workers: 1, max_steps: 60}
env: {max_episode_steps: 30}
extract:
  cluster: {n_skills: 2, seed: 0}
  pretrain: {epochs: 1, hidden_dim: 8, prior_hidden_dim: 8, prior_layers: 2, batch_size: 8, val_fraction: 0.0, max_len: 10}
  algo: {learning_starts: 20, batch_size: 8, buffer_size: 500, policy_kwargs: {net_arch: [8]}}
spirl:
  pretrain: {epochs: 1, hidden_dim: 8, prior_hidden_dim: 8, prior_layers: 2, batch_size: 8, val_fraction: 0.0}
  algo: {learning_starts: 20, batch_size: 8, buffer_size: 500, policy_kwargs: {net_arch: [8]}}
sac:
  algo: {learning_starts: 20, batch_size: 8, buffer_size: 500, policy_kwargs: {net_arch: [8]}}
bc_sac:
  bc: {epochs: 1, batch_size: 64}
  algo: {learning_starts: 20, batch_size: 8, buffer_size: 500, policy_kwargs: {net_arch: [8]}}
"""


def _load_script(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{Path(name).stem}", REPO / "benchmarks" / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_load_script("run.py")  # the command line; it puts benchmarks/ on sys.path for the harness package beside it
from harness.config import SKILL_METHODS, builtin, load_config, milestones, parse_budgets  # noqa: E402
from harness.evaluation import build_model, run_one  # noqa: E402
from harness.report import final_table, report_table, write_report  # noqa: E402
from harness.results import FINAL_COLUMNS, append_row, final_path, finished, read_rows  # noqa: E402
from harness.sweep import extraction_key, prepare_dataset, prepare_extraction, run_dir  # noqa: E402


def test_stage_probe_starts_where_the_expert_begins_the_next_subtask():
    import numpy as np

    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv, subtask_done

    probe = _load_script("stage_probe.py")
    states = probe.expert_starts(stage=1, starts=2, seed=5)
    assert len(states) == 2
    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None)
    try:
        for state, used, last_action in states:
            assert last_action.shape == (9,) and np.abs(last_action).sum() > 0  # the expert's action before the start
            assert 0 < used < 280  # env steps the expert took to get there
            env.reset(seed=0, options={"sim_state": state})
            assert env.tasks_completed == 1  # the microwave, in order
            assert subtask_done(env.data.qpos, "microwave") and not subtask_done(env.data.qpos, "kettle")
    finally:
        env.close()
    with pytest.raises(ValueError, match="--stage must be in"):
        probe.probe("unused", stage=4)


def test_stage_probe_expert_finishes_the_next_subtask_from_a_start_within_its_budget():
    from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv, subtask_distance

    probe = _load_script("stage_probe.py")
    (state, _, _), = probe.expert_starts(stage=1, starts=1, seed=5)
    env = KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None)
    try:
        env.reset(seed=0, options={"sim_state": state})
        start_distance = subtask_distance(env.data.qpos, "kettle")
        hit, kettle_steps, closest = probe.expert_probe(env, state, ["kettle"], seed=0, budget=None)
        assert hit and 0 < kettle_steps < 250 and closest < start_distance
        hit, steps, closest = probe.expert_probe(env, state, ["kettle"], seed=0, budget=5)
        assert not hit and steps == 5  # the budget cuts the plan short
        # a chain counts only when every subtask of it is done: the kettle alone is not the kettle and the burner
        hit_both, steps_both, _ = probe.expert_probe(env, state, ["kettle", "bottom burner"], seed=0, budget=None)
        assert hit_both and steps_both > kettle_steps
    finally:
        env.close()
    with pytest.raises(ValueError, match="--subtasks must be in"):
        probe.probe("unused", stage=3, subtasks=2)


def test_kitchen_world_runs_the_expert_with_the_datas_handover_settings():
    world = _load_script("kitchen_world.py")
    args = world.argparse.Namespace(short_retreats="kettle=1.0", held_handovers="0")
    assert world._expert_kwargs(args) == {"short_retreats": {"kettle": 1.0}, "held_handovers": 0.0}
    # the microwave's plan ends with its retreat before the next subtask, unless every plan is told to skip it
    plain = world.profile_episode(("microwave", "kettle"), 10_000, 80, 0.0)
    short = world.profile_episode(("microwave", "kettle"), 10_000, 80, 0.0, {"short_retreats": 1.0})
    assert "microwave" in plain["first_done"] and "microwave" in short["first_done"]
    assert plain["phase_steps"].get("microwave/retreat", 0) > 0
    assert "microwave/retreat" not in short["phase_steps"]


def test_kitchen_world_reports_the_median_segment_under_other_cluster_seeds():
    import numpy as np

    world = _load_script("kitchen_world.py")
    rng = np.random.default_rng(0)
    # random walks: segments of every length, and K-means solutions that differ with the seed
    episodes = [{"observations": np.cumsum(rng.normal(size=(81, 6)), axis=0), "actions": rng.normal(size=(80, 9))}
                for _ in range(6)]
    one = world.extraction_stats(episodes)
    three = world.extraction_stats(episodes, cluster_seeds=3)
    assert "median_segment_by_cluster_seed" not in one
    by_seed = three["median_segment_by_cluster_seed"]
    assert sorted(by_seed) == [0, 1, 2]
    assert by_seed[0] == one["median_segment"] == three["median_segment"]
    assert all(1 <= m <= 80 for m in by_seed.values())


def test_kitchen_world_sets_each_episodes_last_segment_apart():
    import numpy as np

    from sb3_extract.offline.cluster import Segment

    world = _load_script("kitchen_world.py")
    # two episodes of 100 frames: subtask 0 for 60 frames, then subtask 1; the last segment of episode 0 spans both
    subtask = np.array([0] * 60 + [1] * 40)
    episodes = [{"subtask": subtask}, {"subtask": subtask}]
    segments = [Segment(0, 0, 10, 0), Segment(0, 10, 50, 1), Segment(0, 50, 100, 2),
                Segment(1, 0, 20, 0), Segment(1, 20, 80, 1), Segment(1, 80, 100, 2)]
    stats = world.last_segment_stats(episodes, segments)
    assert stats["median_last_segment"] == 35.0  # 50 and 20
    assert stats["median_segment_without_last"] == 30.0  # 10, 40, 20, 60
    assert stats["last_segments_over_two_subtasks"] == 0.5
    assert "last_segments_over_two_subtasks" not in world.last_segment_stats([{}, {}], segments)


def test_closed_loop_player_runs_each_window_on_the_states_it_meets():
    import numpy as np
    from gymnasium import spaces

    from sb3_extract.offline.cluster import Segment
    from sb3_extract.testing import make_tiny_library

    replay = _load_script("skill_replay.py")
    library = make_tiny_library(spaces.Box(-1, 1, (4,)), spaces.Box(-1, 1, (9,)), n_skills=2, max_len=10,
                                decoder="closed_loop")
    actions = np.random.default_rng(0).uniform(-1, 1, (14, 9)).astype(np.float32)
    segments = [Segment(0, 0, 12, 1), Segment(0, 12, 14, 0)]
    player = replay.ClosedLoopPlayer(library, actions, segments)
    observations = np.random.default_rng(1).normal(size=(15, 4)).astype(np.float32)
    executed = []
    while (action := player(observations[len(executed)])) is not None:
        executed.append(action)
    assert len(executed) == 14 and [w["length"] for w in player.stats()] == [10, 2, 2]
    # the first window's actions are the decoder's, step by step, on those states
    state = library.begin(1, player.z[0][None])
    for t in range(10):
        expected, _ = library.advance(state, observations[t][None])
        np.testing.assert_allclose(executed[t], np.clip(expected[0], -1, 1), rtol=1e-6)
    # steps [5, 12) alone, from inside the first window: its decoder is first advanced over the recorded states 0-4,
    # so on the same states it plays what the whole-episode player played there
    stretch = replay.ClosedLoopPlayer(library, actions, segments, begin=5, end=12, recorded_obs=observations)
    played = []
    while (action := stretch(observations[5 + len(played)])) is not None:
        played.append(action)
    np.testing.assert_allclose(np.array(played), np.array(executed[5:12]), rtol=1e-6)
    assert [w["length"] for w in stretch.stats()] == [5, 2]
    with pytest.raises(ValueError, match="recorded_obs"):
        replay.ClosedLoopPlayer(library, actions, segments, begin=5)


def test_linear_code_replay_cuts_subtasks_into_windows_and_codes_each_from_held_out_ones():
    code = _load_script("linear_code_replay.py")
    labels = np.array([-1, 0, 0, 0, 0, 0, 1, 1, -1])
    assert code.subtask_stretches(labels, 8) == [(1, 6, 0), (6, 8, 1)]
    actions = np.arange(18, dtype=np.float64).reshape(9, 2)
    windows = code.cut_windows(actions, 1, 6, window=3)
    assert [w.shape for w in windows] == [(3, 2), (3, 2)]
    np.testing.assert_array_equal(windows[1], [[8, 9], [10, 11], [0, 0]])  # the last one zero padded
    rng = np.random.default_rng(0)
    fitted = [rng.normal(size=(code.WINDOW, 9)) for _ in range(6)]
    codes = code.WindowCodes({(2, 0): fitted}, max_dims=20)
    # 5 components span 6 centred windows: their own reconstruction is exact; 0 components give the mean
    np.testing.assert_allclose(codes.project((2, 0), fitted[3], 5), fitted[3], atol=1e-9)
    np.testing.assert_allclose(codes.project((2, 0), fitted[3], 0), np.mean(fitted, 0), atol=1e-12)
    other = rng.normal(size=(code.WINDOW, 9))
    error = [((codes.project((2, 0), other, d) - other) ** 2).sum() for d in (0, 2, 5)]
    assert error[0] > error[1] > error[2] > 0  # a held-out window: a nearer projection with more components, never exact
    assert codes.project((2, 1), other, 5) is None  # a group it never saw
    # a 40-step stretch: a 30-step window and a 10-step one; the actions are clipped to the bounds
    episode = np.concatenate([np.zeros((5, 9)), fitted[0], fitted[1][:10]])
    padded = [np.concatenate([w[:10], np.zeros((20, 9))]) for w in fitted]
    codes = code.WindowCodes({(2, 0): fitted, (2, 1): padded}, max_dims=5)
    planned = code.coded_actions(codes, episode, 5, 45, 2, dims=5)
    assert planned.shape == (40, 9) and planned.dtype == np.float32
    np.testing.assert_allclose(planned, np.clip(episode[5:45], -1, 1), atol=1e-6)
    assert np.abs(episode).max() > 1.0
    assert code.coded_actions(codes, episode, 5, 45, 3, dims=5) is None
    # grouped by extracted skill: every window of a segment in its skill's one group, cut from the segment's start;
    # steps outside every segment keep their recorded actions
    pooled = code.WindowCodes({(2, 0): fitted + padded}, max_dims=11)
    plan = code.skill_coded_plan(pooled, episode, [(5, 35, 2), (35, 45, 2)], dims=11)
    np.testing.assert_allclose(plan, np.clip(episode, -1, 1), atol=1e-6)
    assert code.skill_coded_plan(pooled, episode, [(5, 35, 2), (35, 45, 4)], dims=11) is None
    # with parts: a segment's second window in group (skill, 1); parts=2 caps every later window there too
    assert [code.part_index(k, 2) for k in range(4)] == [0, 1, 1, 1]
    assert [code.part_index(k, None) for k in range(3)] == [0, 1, 2] and code.part_index(5, 1) == 0
    with pytest.raises(ValueError, match="parts"):
        code.part_index(0, 0)
    plan = code.skill_coded_plan(codes, episode, [(5, 45, 2)], dims=5, parts=2)
    np.testing.assert_allclose(plan[5:45], np.clip(episode[5:45], -1, 1), atol=1e-6)
    # one code per skill (the default): the second window coded in the first window's group, no longer exact
    pooled_plan = code.skill_coded_plan(codes, episode, [(5, 45, 2)], dims=5)
    np.testing.assert_allclose(pooled_plan[5:35], np.clip(episode[5:35], -1, 1), atol=1e-6)
    assert not np.allclose(pooled_plan[35:45], np.clip(episode[35:45], -1, 1), atol=1e-3)


def test_windows_take_the_argument_prior_mean_at_their_first_recorded_state():
    import numpy as np
    import torch as th
    from gymnasium import spaces

    from sb3_extract.offline.cluster import Segment
    from sb3_extract.testing import make_tiny_library

    replay = _load_script("skill_replay.py")
    library = make_tiny_library(spaces.Box(-1, 1, (4,)), spaces.Box(-1, 1, (9,)), n_skills=2, max_len=10)
    actions = np.random.default_rng(0).uniform(-1, 1, (14, 9)).astype(np.float32)
    observations = np.random.default_rng(1).normal(size=(15, 4)).astype(np.float32)
    segments = [Segment(0, 0, 12, 1), Segment(0, 12, 14, 0)]
    windows, z = replay.encode_windows(library, actions, segments, "prior", observations)
    assert windows == [(0, 10, 1), (10, 12, 1), (12, 14, 0)]
    with th.no_grad():
        mean, _ = library.model.arg_prior(th.as_tensor(observations[[0, 10, 12]]))
    expected = library.model.config.squash(mean[[0, 1, 2], [1, 1, 0]]).numpy()
    np.testing.assert_allclose(z, expected, rtol=1e-6)
    _, encoded = replay.encode_windows(library, actions, segments)
    assert not np.allclose(z, encoded)  # not the encoder's
    plan, _ = replay.skill_plan(library, actions, segments, "prior", observations)
    assert plan.shape == actions.shape
    with pytest.raises(ValueError, match="observations"):
        replay.encode_windows(library, actions, segments, "prior")
    with pytest.raises(ValueError, match="z_source"):
        replay.encode_windows(library, actions, segments, "posterior", observations)


@pytest.mark.parametrize("decoder", ["open_loop", "closed_loop"])
def test_prior_player_runs_the_priors_mode_until_each_skill_stops_itself(decoder):
    import numpy as np
    import torch as th
    from gymnasium import spaces

    from sb3_extract.testing import make_tiny_library

    replay = _load_script("skill_replay.py")
    library = make_tiny_library(spaces.Box(-1, 1, (4,)), spaces.Box(-1, 1, (9,)), n_skills=2, max_len=10,
                                decoder=decoder)
    observations = np.random.default_rng(1).normal(size=(40, 4)).astype(np.float32)
    player = replay.PriorPlayer(library, steps=25)
    executed = []
    while (action := player(observations[len(executed)])) is not None:
        executed.append(action)
    assert len(executed) == 25 and len(player.skills) >= 3  # skills of at most 10 steps
    model = library.model
    with th.no_grad():
        first = th.as_tensor(observations[:1])
        skill = int(model.skill_prior(first).argmax(-1)[0])
        z = model.config.squash(model.arg_prior(first)[0][0, skill]).numpy()
    assert player.skills[0] == skill
    if decoder == "closed_loop":
        state = library.begin(skill, z[None])
        expected = [library.advance(state, observations[t][None])[0][0] for t in range(3)]
    else:
        expected = list(library.decode(skill, z)[0][0, :3])
    np.testing.assert_allclose(np.array(executed[:3]), np.clip(np.array(expected), -1, 1), rtol=1e-5)


@pytest.mark.parametrize("decoder", ["open_loop", "closed_loop"])
def test_replays_start_each_skill_from_the_action_before_it(decoder):
    # a start_from_previous_action library: a stretch's first window starts from the recorded action before it, each
    # later one from the replay's own last action; the priors' player from the action it is given, then its own
    import numpy as np
    import torch as th
    from gymnasium import spaces

    from sb3_extract.offline.cluster import Segment
    from sb3_extract.testing import make_tiny_library

    replay = _load_script("skill_replay.py")
    library = make_tiny_library(spaces.Box(-1, 1, (4,)), spaces.Box(-1, 1, (9,)), n_skills=2, max_len=10,
                                decoder=decoder, start_from_previous_action=True)
    actions = np.random.default_rng(0).uniform(-1, 1, (14, 9)).astype(np.float32)
    observations = np.random.default_rng(1).normal(size=(15, 4)).astype(np.float32)
    segments = [Segment(0, 0, 12, 1), Segment(0, 12, 14, 0)]

    def execute(skill, z, prev, first, steps):
        if decoder == "open_loop":
            return np.clip(library.decode(skill, z, prev_action=prev[None])[0][0, :steps], -1, 1)
        state = library.begin(skill, z[None], prev_action=prev[None])
        return np.array([np.clip(library.advance(state, observations[first + t][None])[0][0], -1, 1)
                         for t in range(steps)])

    if decoder == "open_loop":
        played, _ = replay.skill_plan(library, actions, segments)
        z = replay.encode_windows(library, actions, segments)[1]
    else:
        player = replay.ClosedLoopPlayer(library, actions, segments, begin=10, end=14, recorded_obs=observations)
        played = [None] * 10
        while (action := player(observations[len(played)])) is not None:
            played.append(action)
        z = player.z
    if decoder == "open_loop":  # the first window starts from zero (the episode's start)
        np.testing.assert_allclose(played[:10], execute(1, z[0], np.zeros(9, np.float32), 0, 10), rtol=1e-5)
    # the window at step 10: from the plan's own step 9 (open loop) or, the stretch's start, the recorded step 9
    before = played[9] if decoder == "open_loop" else actions[9]
    np.testing.assert_allclose(np.array(played[10:12]), execute(1, z[1], before, 10, 2), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.array(played[12:14]), execute(0, z[2], np.asarray(played[11]), 12, 2), rtol=1e-5,
                               atol=1e-6)
    prior_player = replay.PriorPlayer(library, steps=12, prev_action=actions[3])
    prior_played = []
    while (action := prior_player(observations[len(prior_played)])) is not None:
        prior_played.append(action)
    skill = prior_player.skills[0]
    first = replay.PriorPlayer(library, steps=1, prev_action=np.zeros(9, np.float32))
    assert not np.allclose(first(observations[0]), prior_played[0])  # the given action changes the first step
    model = library.model
    with th.no_grad():
        z0 = model.config.squash(model.arg_prior(th.as_tensor(observations[:1]))[0][0, skill]).numpy()
    np.testing.assert_allclose(prior_played[:2], execute(skill, z0, actions[3], 0, 2), rtol=1e-5, atol=1e-6)


def test_skill_plan_covers_every_step_in_windows():
    # a 23-step segment and a 4-step one, max length 10: windows 10 + 10 + 3 and 4, in order, as many steps as the data
    import numpy as np
    from gymnasium import spaces

    from sb3_extract.offline.cluster import Segment
    from sb3_extract.testing import make_tiny_library

    replay = _load_script("skill_replay.py")
    library = make_tiny_library(spaces.Box(-1, 1, (4,)), spaces.Box(-1, 1, (9,)), n_skills=2, max_len=10)
    actions = np.random.default_rng(0).uniform(-1, 1, (27, 9)).astype(np.float32)
    plan, stats = replay.skill_plan(library, actions, [Segment(0, 0, 23, 1), Segment(0, 23, 27, 0)])
    assert plan.shape == actions.shape and np.all(np.abs(plan) <= 1)
    assert [w["length"] for w in stats] == [10, 10, 3, 4]


def test_closed_loop_variants_derive_from_their_base_section(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY_CONFIG)
    loaded = load_config(config)
    assert loaded["extract_cl"]["pretrain"] == {**loaded["extract"]["pretrain"], "decoder": "closed_loop"}
    assert loaded["spirl_cl"]["algo"] == loaded["spirl"]["algo"] and "decoder" not in loaded["spirl"]["pretrain"]
    config.write_text(TINY_CONFIG + "spirl_cl:\n  horizon: 5\n")
    assert load_config(config)["spirl_cl"] == {"horizon": 5}  # a section of its own replaces the default


def _run(*args: str) -> str:
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(RUN), *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout


def _run_script(name: str, *args: str) -> str:
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / name), *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_sweep_report_and_resume(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY_CONFIG)
    out = tmp_path / "results"
    common = ["--seeds", "0", "--eval-every", "40", "--eval-episodes", "1", "--out", str(out), "--config", str(config)]
    log = _run("--methods", "extract,spirl,sac,bc_sac", "--env-steps", "80", "--jobs", "2", *common)
    csv_path = out / "kitchen.csv"
    rows = _rows(csv_path)
    assert list(rows[0])[:4] == ["method", "seed", "env_steps", "return"]
    got = sorted((r["method"], int(r["env_steps"])) for r in rows)
    assert got == sorted((m, s) for m in ("extract", "spirl", "sac", "bc_sac") for s in (0, 40, 80))
    for row in rows:
        assert 0.0 <= float(row["return"]) <= 4.0 and 0.0 <= float(row["return_stochastic"]) <= 4.0
        assert int(row["actual_env_steps"]) >= int(row["env_steps"])
    spirl_steps = [int(r["actual_env_steps"]) for r in rows if r["method"] == "spirl"]
    assert all(s % 10 == 0 for s in spirl_steps)  # SPiRL skills are exactly H=10 env steps
    assert "behaviour cloning" in log
    # shared artifacts are cached once under the results folder
    cache = out / "cache"
    assert (cache / ".gitignore").read_text().splitlines()[-1] == "*"
    assert len(list(cache.glob("dataset_e3_s0_g*"))) == 1
    assert len(list(cache.glob("library_extract_*/final_library"))) == 1
    assert len(list(cache.glob("library_spirl_*/final_library"))) == 1

    # a second identical sweep computes nothing
    before = csv_path.read_text()
    log = _run("--methods", "extract,spirl,sac,bc_sac", "--env-steps", "80", "--jobs", "1", *common)
    assert log.count("skipped") == 4
    assert csv_path.read_text() == before

    # a longer budget resumes from the checkpoint (model + replay buffer), not from scratch; a closed-loop variant
    # gets its own library (same extraction)
    log = _run("--methods", "sac,spirl,extract_cl", "--env-steps", "120", "--jobs", "1", *common)
    assert "[sac seed 0] resuming from 80 env steps" in log
    assert "[spirl seed 0] resuming from 80 env steps" in log
    rows = _rows(csv_path)
    assert len(rows) == 18
    assert [int(r["env_steps"]) for r in rows if r["method"] == "extract_cl"] == [0, 40, 80, 120]
    from sb3_extract.library import SkillLibrary

    assert SkillLibrary.load(next(cache.glob("library_extract_cl_*/final_library"))).closed_loop
    assert len(list(cache.glob("extraction_*"))) == 1
    sac = [r for r in rows if r["method"] == "sac"]
    assert [int(r["env_steps"]) for r in sac] == [0, 40, 80, 120]
    assert float(sac[-1]["train_wall_s"]) >= float(sac[-2]["train_wall_s"])  # cumulative over the two sessions

    write_report(out)  # in process (`run.py report` is the same call): saves one interpreter start
    assert (out / "kitchen.png").stat().st_size > 10_000
    table = (out / "kitchen.md").read_text()
    for method in ("extract", "spirl", "sac", "bc_sac"):
        assert f"| {method} | 1 |" in table
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*.tmp"))

    # skill_replay.py on the sweep's cached dataset, extraction and EXTRACT library
    replay = _load_script("skill_replay.py")
    library = str(next(p for p in cache.glob("library_extract_*/final_library") if "_cl_" not in str(p)))
    dataset = str(next(cache.glob("dataset_e3_s0_g*")))
    result = replay.evaluate(library, dataset, str(next(cache.glob("extraction_*"))), 2, 0.01)
    assert result["episodes"] == 2 and [r["episode"] for r in result["results"]] == [0, 1]
    for r in result["results"]:
        assert all(0 <= r[key] <= 4 for key in ("data", "raw", "skills"))
    summary = result["summary"]
    assert 1 <= summary["predicted_length"] <= 10 and 1 <= summary["length"] <= 10 and summary["abs_error"] > 0
    # each subtask alone from the recorded state where the expert started it
    alone = replay.subtask_replay(library, dataset, str(next(cache.glob("extraction_*"))), 2, 0.01)
    assert alone["per_subtask"] and all(t["attempts"] >= 1 and all(0 <= t[k] <= 1 for k in ("raw", "skills", "priors"))
                                        for t in alone["per_subtask"].values())
    assert replay._runs(np.array([5, 5, -1, 2, 2, 2])) == [(0, 2, 5), (3, 6, 2)]
    assert len(alone["attempts"]) == sum(t["attempts"] for t in alone["per_subtask"].values())
    for a, b in itertools.pairwise(alone["attempts"]):  # each attempt's context: what its episode did before
        if a["episode"] == b["episode"]:
            assert b["after"][: len(a["after"]) + 1] == a["after"] + [a["subtask"]]
    # the priors alone, as PriorSAC starts: sampled and mode, reproducible per env seed
    priors = replay.prior_rollouts(library, 2, max_episode_steps=25)
    assert priors["episodes"] == 2
    for mode in ("stochastic", "deterministic"):
        assert len(priors[mode]["returns"]) == 2 and all(0 <= r <= 4 for r in priors[mode]["returns"])
    skills = priors["deterministic"]["skills"]
    assert all(seq and all(0 <= k < 2 for k in seq) for seq in skills)
    assert replay.prior_rollouts(library, 2, max_episode_steps=25)["deterministic"]["skills"] == skills
    # a closed-loop library is replayed one decoder step per env step, over as many steps as the data
    cl_library = str(next(cache.glob("library_extract_cl_*/final_library")))
    alone = replay.subtask_replay(cl_library, dataset, str(next(cache.glob("extraction_*"))), 1, 0.01)
    assert alone["per_subtask"] and all(0 <= t["skills"] <= 1 for t in alone["per_subtask"].values())
    result = replay.evaluate(cl_library, dataset, str(next(cache.glob("extraction_*"))), 2, 0.01)
    assert result["episodes"] == 2 and all(0 <= r["skills"] <= 4 for r in result["results"])
    assert 1 <= result["summary"]["predicted_length"] <= 10 and result["summary"]["abs_error"] > 0


def test_select_by_replay_keeps_the_epoch_whose_skills_miss_the_fewest_subtasks(tmp_path):
    import json

    from harness.sweep import _select_by, build_extract_library

    from sb3_extract.library import SkillLibrary

    config_path = tmp_path / "tiny.yaml"
    # 90 steps: the microwave, the first subtask of these episodes, is done in each
    picked = "{base: extract, select_by: {replay_episodes: 2, every_epochs: 1}, pretrain: {epochs: 2}}"
    config_path.write_text(TINY_CONFIG.replace("max_steps: 60", "max_steps: 90") + f"variants:\n  picked: {picked}\n")
    config = load_config(config_path)
    cache = tmp_path / "cache"
    cache.mkdir()
    dataset = prepare_dataset(cache, config, None)
    picked = build_extract_library(cache, dataset, config, "picked")
    stats = SkillLibrary.load(picked).stats["pretrain"]
    history = json.loads((picked.parent / "history.json").read_text())
    misses = [h["val/replay_miss"] for h in history]
    assert len(misses) == 2 and all(0.0 <= m <= 1.0 for m in misses)
    assert stats["best_metric"] == "val/replay_miss" and stats["best_value"] == min(misses)
    assert stats["best_epoch"] == int(np.argmin(misses)) + 1
    # selection is part of the library's identity: the same settings without it are another library
    config["unpicked"] = {k: v for k, v in config["picked"].items() if k != "select_by"}
    config["variants"]["unpicked"] = "extract"
    assert build_extract_library(cache, dataset, config, "unpicked").parent != picked.parent
    for bad in ({"episodes": 2}, {"replay_episodes": 0}):
        with pytest.raises(ValueError, match="select_by takes replay_episodes"):
            _select_by({"select_by": bad})


def test_raw_replay_reproduces_generated_episodes(tmp_path):
    # reset with the recorded seed, then the recorded start state: the recorded actions give the recorded completions

    from sb3_extract.envs.kitchen import ALL_SUBTASKS
    from sb3_extract.envs.kitchen_data import generate_kitchen_dataset, load_kitchen_dataset

    replay = _load_script("skill_replay.py")
    # the first three orders start with the microwave: done within 90 steps
    path = generate_kitchen_dataset(tmp_path / "kitchen", episodes=3, seed=3, workers=1, max_steps=90)
    dataset = load_kitchen_dataset(path)
    seeds = replay.episode_seeds(dataset)
    assert len(set(seeds)) == 3
    recorded = []
    for index, episode in enumerate(dataset.iterate_episodes()):
        order = [ALL_SUBTASKS[s] for s in dict.fromkeys(episode.infos["subtask"].tolist()) if s >= 0]
        completed = int(episode.infos["tasks_completed"][-1])
        recorded.append(completed)
        raw = replay.replay(order, episode.infos["sim_state"][0], episode.actions, 0.01, seed=seeds[index])
        assert raw == completed
    assert sum(recorded) >= 2  # the check is not vacuous: subtasks were done


def test_dataset_cache_knows_the_generator(tmp_path, monkeypatch):
    # data made by another generator version (or by the old, unversioned key) is never reused: a new folder is made
    from sb3_extract.envs import kitchen_data

    made: list[Path] = []

    settings: list[dict] = []

    def fake_generate(path, **kwargs):
        (Path(path) / "data").mkdir(parents=True)
        made.append(Path(path))
        settings.append(kwargs)
        return Path(path)

    monkeypatch.setattr(kitchen_data, "generate_kitchen_dataset", fake_generate)
    monkeypatch.setattr(kitchen_data, "load_kitchen_dataset", lambda path: None)
    config = {"dataset": {"episodes": 3, "seed": 0, "workers": 1, "max_steps": 60, "action_noise": 0.03,
                          "retreat_turn": 0.0, "short_retreats": 0.0, "held_handovers": 0.0, "finish_last_plan": False}}
    (tmp_path / "dataset_e3_s0").mkdir()  # a stale cache under the old key
    first = prepare_dataset(tmp_path, config, None)
    assert made == [first] and first.name.startswith("dataset_e3_s0_g")
    assert prepare_dataset(tmp_path, config, None) == first and len(made) == 1  # same generator: reused
    monkeypatch.setattr(kitchen_data, "GENERATOR_VERSION", kitchen_data.GENERATOR_VERSION + 1)
    second = prepare_dataset(tmp_path, config, None)
    assert second != first and made == [first, second]
    monkeypatch.setattr(kitchen_data, "generator_source_hash", lambda: "0" * 12)  # an edited expert
    third = prepare_dataset(tmp_path, config, None)
    assert third not in (first, second) and len(made) == 3
    turned = {"dataset": {**config["dataset"], "retreat_turn": 0.4}}  # another setting of the expert: another folder
    fourth = prepare_dataset(tmp_path, turned, None)
    assert fourth not in (first, second, third) and made[-1] == fourth and settings[-1]["retreat_turn"] == 0.4
    cut = {"dataset": {**config["dataset"], "short_retreats": 0.5}}
    fifth = prepare_dataset(tmp_path, cut, None)
    assert fifth not in (first, second, third, fourth) and settings[-1]["short_retreats"] == 0.5
    held = {"dataset": {**config["dataset"], "held_handovers": 0.25}}
    assert prepare_dataset(tmp_path, held, None) not in made[:-1] and settings[-1]["held_handovers"] == 0.25
    kettle = {"dataset": {**config["dataset"], "held_handovers": {"kettle": 0.25}}}  # per subtask: yet another
    assert prepare_dataset(tmp_path, kettle, None) not in made[:-1] and settings[-1]["held_handovers"] == {"kettle": 0.25}
    finished = {"dataset": {**config["dataset"], "finish_last_plan": True}}
    assert prepare_dataset(tmp_path, finished, None) not in made[:-1] and settings[-1]["finish_last_plan"] is True
    noisy = {"dataset": {**config["dataset"], "action_noise": 0.1}}
    assert prepare_dataset(tmp_path, noisy, None) not in made[:-1] and settings[-1]["action_noise"] == 0.1
    with pytest.raises(ValueError, match="unknown subtasks"):
        prepare_dataset(tmp_path, {"dataset": {**config["dataset"], "held_handovers": {"kettel": 0.25}}}, None)


def test_skills_from_subtask_labels_are_cut_into_parts_and_keyed_apart(tmp_path):
    from sb3_extract.envs.kitchen_data import generate_kitchen_dataset, load_kitchen_dataset
    from sb3_extract.offline.extraction_io import load_extraction

    path = generate_kitchen_dataset(tmp_path / "kitchen", episodes=2, seed=3, workers=1, max_steps=90)
    (tmp_path / "base.yaml").write_text(TINY_CONFIG)
    variants = tmp_path / "ablations.yaml"
    variants.write_text("base_config: base.yaml\nvariants:\n"
                        "  sub2: {base: extract, skills_from: subtasks, parts: 2}\n"
                        "  sub3: {base: extract, skills_from: subtasks, parts: 3}\n"
                        "  rew2: {base: extract, skills_from: rewards, parts: 2}\n"
                        "  fin2: {base: extract, skills_from: finishes, parts: 2}\n"
                        "  bad: {base: extract, skills_from: words}\n")
    config = load_config(variants)
    keys = {m: extraction_key(path, config, m) for m in ("extract", "sub2", "sub3", "rew2")}
    assert len(set(keys.values())) == 4
    folder = prepare_extraction(tmp_path / "cache", path, config, "sub2")
    assert folder.name == f"extraction_{keys['sub2']}"
    result = load_extraction(folder)[0]
    assert result.clusterer is None
    max_len = config["sub2"]["pretrain"]["max_len"]  # the skills' window: the pretraining's
    for index, episode in enumerate(load_kitchen_dataset(path).iterate_episodes()):
        subtask = np.asarray(episode.infos["subtask"])[: len(episode.actions)]
        mine = [s for s in result.segments if s.trajectory == index]
        assert mine[0].start == 0 and mine[-1].end == len(subtask)  # every step in one segment
        for seg in mine:
            assert np.all(subtask[seg.start : seg.end] == seg.skill // 2)  # one subtask per segment
            run_start = seg.start
            while run_start > 0 and subtask[run_start - 1] == subtask[seg.start]:
                run_start -= 1
            assert seg.skill % 2 == min((seg.start - run_start) // max_len, 1)  # its part of the subtask
    assert any(s.skill % 2 == 1 for s in result.segments)  # a subtask ran past one window
    # cut at the rewards (an episode long enough for two subtasks): the first subtask's segment ends at its reward,
    # where the expert's own label still runs on (it puts the object down and backs off)
    longer = generate_kitchen_dataset(tmp_path / "kitchen2", episodes=1, seed=3, workers=1, max_steps=200)
    by_reward = load_extraction(prepare_extraction(tmp_path / "cache", longer, config, "rew2"))[0]
    episode = next(iter(load_kitchen_dataset(longer).iterate_episodes()))
    first_reward = int(np.flatnonzero(np.asarray(episode.rewards) > 0)[0])
    subtask = np.asarray(episode.infos["subtask"])[: len(episode.actions)]
    assert subtask[first_reward + 1] == subtask[first_reward]  # the expert's label runs past the reward
    assert first_reward + 1 in {s.end for s in by_reward.segments}
    after = next(s for s in by_reward.segments if s.start == first_reward + 1)
    assert after.skill // 2 != subtask[first_reward] and after.skill % 2 == 0  # the next subtask's first part
    # as "finish" skills: the same steps get label 7 + the rewarded subtask (7 subtasks), the next subtask's start keeps
    finishes = load_extraction(prepare_extraction(tmp_path / "cache", longer, config, "fin2"))[0]
    next_label = first_reward + 1 + int(np.argmax(subtask[first_reward + 1 :] != subtask[first_reward]))
    skill_at = {t: seg.skill for seg in finishes.segments for t in range(seg.start, seg.end)}
    assert {skill_at[t] // 2 for t in range(first_reward + 1, next_label)} == {7 + subtask[first_reward]}
    assert skill_at[next_label] // 2 == subtask[next_label]  # the expert's next subtask keeps its own skills
    with pytest.raises(ValueError, match="'subtasks'"):
        extraction_key(path, config, "bad")


def test_clustered_skills_take_an_embedder_with_arguments_and_parts_and_keep_the_old_keys(tmp_path):
    from harness.config import short_hash

    from sb3_extract.envs.kitchen import subtask_object_columns
    from sb3_extract.envs.kitchen_data import generate_kitchen_dataset
    from sb3_extract.offline.cluster import ClusterConfig
    from sb3_extract.offline.extraction_io import load_extraction

    path = generate_kitchen_dataset(tmp_path / "kitchen", episodes=2, seed=3, workers=1, max_steps=90)
    columns, groups = subtask_object_columns()
    (tmp_path / "base.yaml").write_text(TINY_CONFIG)
    variants = tmp_path / "motion.yaml"
    variants.write_text("base_config: base.yaml\nvariants:\n"
                        f"  motion: {{base: extract, parts: 2, embedder: {{name: state, indices: {columns}}}, "
                        f"cluster: {{diff: motion, motion_groups: {groups}}}}}\n"
                        "  first_past: {base: extract, cluster: {motion_past: 3}}\n"
                        "  bad: {base: extract, embedder: {indices: [1]}}\n")
    config = load_config(variants)
    assert config["motion"]["embedder"] == {"name": "state", "indices": columns}  # replaces the base's name
    assert config["motion"]["cluster"]["n_skills"] == 2  # a mapping merges over the base's
    # the key of a section without motion features is what it was before they existed
    old = short_hash([str(path.resolve()), "state", {k: v for k, v in ClusterConfig(n_skills=2).to_dict().items()
                                                     if not k.startswith("motion_")}])
    assert extraction_key(path, config, "extract") == extraction_key(path, config, "first_past") == old
    folder = prepare_extraction(tmp_path / "cache", path, config, "motion")
    assert folder.name == f"extraction_{extraction_key(path, config, 'motion')}" != f"extraction_{old}"
    result, meta = load_extraction(folder)
    assert meta["embedder"] == {"name": "state", "kwargs": {"indices": columns}} and meta["parts"] == 2
    assert result.n_skills == 4 and result.clusterer is None  # 2 clusters x 2 parts
    assert result.stats["before_parts"]["fit"]["n_frames"] == sum(len(lab) for lab in result.labels)
    max_len = config["motion"]["pretrain"]["max_len"]
    assert all(s.skill % 2 == 1 or len(s) <= max_len for s in result.segments)
    with pytest.raises(ValueError, match="embedder must be a name"):
        extraction_key(path, config, "bad")


@pytest.mark.parametrize("path", sorted((REPO / "benchmarks" / "configs").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_config_builds_its_methods_settings(path):
    # a typo in a YAML row (a key, a cluster or pretraining setting) fails here, not hours into a sweep
    from harness.sweep import _pretrain_config, _select_by

    config = load_config(path)
    skill_methods = [m for m in [*config["variants"], *SKILL_METHODS] if m in config and builtin(config, m) in SKILL_METHODS]
    assert skill_methods, f"{path.name} has no skill method"
    for method in skill_methods:
        section = config[method]
        assert _pretrain_config(section).model is not None
        if builtin(config, method).startswith("extract"):
            assert len(extraction_key(Path("data"), config, method)) == 10
            _select_by(section)


def test_the_motion_row_groups_the_kitchens_objects():
    from sb3_extract.envs.kitchen import subtask_object_columns

    config = load_config(REPO / "benchmarks" / "configs" / "kitchen_kettle_held.yaml")
    section = config["extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_gamma095_single_arg_floor4"]
    columns, groups = subtask_object_columns()
    assert section["embedder"] == {"name": "state", "indices": columns}
    assert section["cluster"]["motion_groups"] == groups and section["cluster"]["n_skills"] == len(groups)


def test_each_table_keeps_its_own_checkpoints(tmp_path):
    # a variant config with the main table's method names (kitchen_turned_retreats.yaml: another dataset, "extract")
    # must not find the main table's checkpoints; the main table's runs stay where the docs say
    main = run_dir(tmp_path, "kitchen", "extract", 0)
    assert main == tmp_path / "runs" / "extract" / "seed0"
    turned = run_dir(tmp_path, "turned", "extract", 0)
    assert turned == tmp_path / "runs" / "turned" / "extract" / "seed0" and turned != main
    assert run_dir(tmp_path, "ablations", "extract_smdp", 2).parent.parent.name == "ablations"


def _write(path: Path, rows: list[tuple]) -> None:
    for method, seed, steps, ret, wall in rows:
        append_row(path, {"method": method, "seed": seed, "env_steps": steps, "return": ret,
                                  "return_stochastic": ret, "return_std": 0, "return_stochastic_std": 0,
                                  "actual_env_steps": steps, "train_wall_s": wall, "train_env_steps_per_s": 0,
                                  "eval_wall_s": 0, "config": "x"})


def test_report_table_by_hand(tmp_path):
    path = tmp_path / "kitchen.csv"
    # extract: seeds reach mean 1.5 at 100k and mean 3.0 at 300k; sac never leaves 0 within 100k
    _write(path, [("extract", 0, 0, 0.0, 0), ("extract", 1, 0, 0.0, 0),
                  ("extract", 0, 100_000, 1.0, 500), ("extract", 1, 100_000, 2.0, 500),
                  ("extract", 0, 300_000, 3.0, 1500), ("extract", 1, 300_000, 3.0, 1500),
                  ("sac", 0, 0, 0.0, 0), ("sac", 0, 100_000, 0.0, 2500)])
    lines = report_table(read_rows(path), "return")
    extract = next(line for line in lines if line.startswith("| extract"))
    cells = [c.strip() for c in extract.strip("|").split("|")]
    assert cells[:3] == ["extract", "2", "300k"]
    assert cells[3] == "1.50 +- 0.50 (n=2)" and cells[4] == "3.00 +- 0.00 (n=2)" and cells[5] == "not run"
    assert cells[6:9] == ["100k", "300k", "300k"]
    assert cells[9:] == ["500", "200"]  # 300k steps in 1500 s
    sac = [c.strip() for c in next(line for line in lines if line.startswith("| sac")).strip("|").split("|")]
    assert sac[6:9] == ["> 100k", "> 100k", "> 100k"] and sac[-1] == "40"


def test_final_evaluation_runs_once_per_run_at_its_budget(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY_CONFIG)
    out = tmp_path / "results"
    common = ["--methods", "sac,spirl", "--seeds", "0", "--eval-every", "40", "--eval-episodes", "1", "--jobs", "1",
              "--out", str(out), "--config", str(config)]
    log = _run("--env-steps", "40", "--final-episodes", "2", *common)
    final = out / "kitchen_final.csv"
    assert final == final_path(out / "kitchen.csv")
    rows = _rows(final)
    assert list(rows[0]) == FINAL_COLUMNS
    assert sorted((r["method"], int(r["env_steps"]), int(r["episodes"])) for r in rows) == [("sac", 40, 2),
                                                                                          ("spirl", 40, 2)]
    assert all(0.0 <= float(r["return"]) <= 4.0 and float(r["eval_wall_s"]) > 0 for r in rows)
    assert "[spirl seed 0] final evaluation at 40 env steps, 2 episodes" in log
    milestone_rows = {r["method"]: r["config"] for r in _rows(out / "kitchen.csv")}
    assert {r["method"]: r["config"] for r in rows} == milestone_rows  # the same runs' settings

    # rerun: nothing trained, nothing evaluated again; a longer budget trains on and evaluates at the new budget;
    # another episode count is another row
    before = final.read_text()
    log = _run("--env-steps", "40", "--final-episodes", "2", *common)
    assert log.count("skipped") == 2 and final.read_text() == before
    _run("--env-steps", "80", "--final-episodes", "2", *common)
    _run("--env-steps", "80", "--final-episodes", "3", "--methods", "sac", *common[2:])
    got = sorted((r["method"], int(r["env_steps"]), int(r["episodes"])) for r in _rows(final))
    assert got == [("sac", 40, 2), ("sac", 80, 2), ("sac", 80, 3), ("spirl", 40, 2), ("spirl", 80, 2)]
    assert [int(r["env_steps"]) for r in _rows(out / "kitchen.csv") if r["method"] == "sac"] == [0, 40, 80]
    write_report(out)
    table = (out / "kitchen.md").read_text()
    assert "## Final evaluation" in table and "| sac | 80 | 3 | 1 |" in table
    with pytest.raises(ValueError, match="--final-episodes"):
        _load_script("run.py").main(["--final-episodes", "-1", "--methods", "sac", "--out", str(tmp_path / "x")])


def test_final_evaluations_at_kept_milestones_of_a_longer_run(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY_CONFIG)
    out = tmp_path / "results"
    common = ["--methods", "sac", "--seeds", "0", "--eval-every", "40", "--eval-episodes", "1", "--jobs", "1",
              "--out", str(out), "--config", str(config), "--final-episodes", "2"]
    log = _run("--env-steps", "120", "--final-at", "40", *common)
    assert "[sac seed 0] final evaluation at 40 env steps, 2 episodes" in log
    assert sorted(int(r["env_steps"]) for r in _rows(out / "kitchen_final.csv")) == [40, 120]
    # the milestone's model stays beside the latest checkpoint; the others' files go
    run_files = sorted(p.name for p in (out / "cache" / "runs" / "sac" / "seed0").iterdir()
                       if p.suffix in (".zip", ".pkl"))
    assert run_files == ["buffer_120.pkl", "model_120.zip", "model_40.zip"]
    # a rerun asking for a milestone whose model was not kept says so and evaluates nothing else again
    before = (out / "kitchen_final.csv").read_text()
    log = _run("--env-steps", "120", "--final-at", "40,80", *common)
    assert "no final evaluation at 80 env steps" in log and "no model was kept there" in log
    assert (out / "kitchen_final.csv").read_text() == before
    main = _load_script("run.py").main
    with pytest.raises(ValueError, match="--final-at needs --final-episodes"):
        main(["--final-at", "40", "--methods", "sac", "--out", str(tmp_path / "x")])
    with pytest.raises(ValueError, match=r"positive multiples of --eval-every \(40\), got \[50\]"):
        main(["--final-at", "50", "--eval-every", "40", "--final-episodes", "2", "--methods", "sac", "--out",
              str(tmp_path / "x")])


def test_final_table_by_hand(tmp_path):
    path = tmp_path / "kitchen_final.csv"
    for seed, ret in ((1, 2.0), (0, 3.0)):
        append_row(path, {"method": "extract", "seed": seed, "env_steps": 300_000, "return": ret,
                          "return_stochastic": ret - 1, "return_std": 0, "return_stochastic_std": 0, "episodes": 20,
                          "eval_wall_s": 1, "config": "x"}, columns=FINAL_COLUMNS)
    lines = final_table(read_rows(path))
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells == ["extract", "300k", "20", "2", "2.50 +- 0.50", "1.50 +- 0.50", "0: 3.00, 1: 2.00"]


def test_report_of_chosen_methods_from_several_tables(tmp_path):
    # a variant world's rows beside the main table's SAC and oracle rows, which do not depend on the data
    _write(tmp_path / "world.csv", [("extract", 0, 0, 2.0, 0), ("extract", 0, 100_000, 3.0, 500),
                                    ("other", 0, 0, 1.0, 0)])
    _write(tmp_path / "kitchen.csv", [("extract", 0, 0, 1.0, 0), ("sac", 0, 0, 0.0, 0), ("sac", 0, 100_000, 0.0, 50),
                                      ("oracle", 0, 0, 3.9, 0)])
    append_row(tmp_path / "world_final.csv", {"method": "extract", "seed": 0, "env_steps": 100_000, "return": 3.5,
                                              "return_stochastic": 3.0, "return_std": 0, "return_stochastic_std": 0,
                                              "episodes": 20, "eval_wall_s": 1, "config": "x"}, columns=FINAL_COLUMNS)
    png, md = write_report(tmp_path, "world,kitchen", methods=["extract", "sac", "oracle"], name="world_main")
    assert png == tmp_path / "world_main.png" and png.stat().st_size > 0
    text = md.read_text()
    assert "`world.csv`, `kitchen.csv` (extract from `world.csv`; sac, oracle from `kitchen.csv`)" in text
    assert "From `world_final.csv`:" in text
    extract = [line for line in text.splitlines() if line.startswith("| extract |")]
    assert extract[0].split("|")[4].strip() == "3.00 +- 0.00 (n=1)"  # the world's extract, not the main table's
    assert "| extract | 100k | 20 | 1 | 3.50 +- 0.00" in text
    assert "| sac |" in text and "| oracle |" in text and "| other |" not in text
    assert not (tmp_path / "world.md").exists()
    for kwargs, message in ((dict(methods=["extract", "sac"], name=None), "needs a name"),
                            (dict(methods=["extract", "nope"], name="x"), "No rows of nope")):
        with pytest.raises(ValueError, match=message):
            write_report(tmp_path, "world,kitchen", **kwargs)


def test_sac_and_the_oracle_need_no_dataset(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY_CONFIG)
    out = tmp_path / "results"
    log = _run("--methods", "sac,oracle", "--env-steps", "40", "--seeds", "0", "--eval-every", "40", "--eval-episodes",
               "1", "--jobs", "1", "--out", str(out), "--config", str(config))
    assert not list((out / "cache").glob("dataset_*"))  # nothing generated
    rows = _rows(out / "kitchen.csv")
    oracle = [r for r in rows if r["method"] == "oracle"]
    assert [int(r["env_steps"]) for r in oracle] == [0]  # one row: it does not learn
    assert 0.0 <= float(oracle[0]["return"]) <= 4.0 and float(oracle[0]["eval_wall_s"]) > 0
    assert [int(r["env_steps"]) for r in rows if r["method"] == "sac"] == [0, 40]
    assert "[oracle seed 0] return" in log
    assert "[oracle seed 0] already in" in _run("--methods", "oracle", "--seeds", "0", "--jobs", "1", "--out", str(out),
                                                "--config", str(config))


def test_oracle_is_a_ceiling_line_in_the_report(tmp_path):
    path = tmp_path / "kitchen.csv"
    _write(path, [("oracle", 0, 0, 3.5, 0), ("oracle", 1, 0, 3.9, 0), ("sac", 0, 0, 0.0, 0), ("sac", 0, 100_000, 0.0, 50)])
    lines = report_table(read_rows(path), "return")
    cells = [c.strip() for c in next(line for line in lines if line.startswith("| oracle")).strip("|").split("|")]
    assert cells[:3] == ["oracle", "2", "-"]
    assert cells[3:6] == ["3.70 +- 0.20"] * 3  # the same ceiling at every budget
    assert set(cells[6:]) == {"-"}
    write_report(tmp_path)
    assert "| oracle | 2 |" in (tmp_path / "kitchen.md").read_text()


def test_variants_merge_over_their_base_and_are_checked(tmp_path):
    (tmp_path / "base.yaml").write_text(TINY_CONFIG)
    path = tmp_path / "ablations.yaml"
    path.write_text("base_config: base.yaml\nenv: {gamma: 0.9}\nvariants:\n"
                    "  kl_sum: {base: extract, algo: {kl_reduction: sum}}\n"
                    "  thr: {base: extract, wrapper: {progress_threshold: 0.5}}\n")
    config = load_config(path)
    base = load_config(tmp_path / "base.yaml")
    assert config["variants"] == {"kl_sum": "extract", "thr": "extract"}
    assert config["env"] == {**base["env"], "gamma": 0.9}  # this file's keys on top of the base file's
    assert config["kl_sum"]["algo"] == {**base["extract"]["algo"], "kl_reduction": "sum"}  # one argument changed
    assert config["kl_sum"]["pretrain"] == base["extract"]["pretrain"]
    assert config["thr"]["wrapper"] == {"progress_threshold": 0.5} and "wrapper" not in config["extract"]
    assert builtin(config, "thr") == "extract" and builtin(config, "sac") == "sac"
    for bad, message in (("  x: {base: nope}", "needs base"), ("  sac: {base: extract}", "taken by a built-in"),
                         ("  x: {base: sac, pretrain: {epochs: 1}}", "unknown keys")):
        path.write_text(f"base_config: base.yaml\nvariants:\n{bad}\n")
        with pytest.raises(ValueError, match=message):
            load_config(path)


def test_skill_rows_keep_the_settings_they_were_measured_with_unless_their_section_says_otherwise(tmp_path):
    # the rows measured before PriorSAC's defaults changed (the single sample, the skill-ratio floor) keep running as
    # they were measured
    from sb3_extract.testing import PointGoalEnv, make_tiny_library
    from sb3_extract.wrapper import SkillEnvWrapper

    (tmp_path / "base.yaml").write_text(TINY_CONFIG)
    path = tmp_path / "single.yaml"
    path.write_text("base_config: base.yaml\nvariants:\n"
                    "  single: {base: extract, algo: {per_skill_args: false, skill_ratio_floor: 1.0e-3}}\n")
    config = load_config(path)
    point = PointGoalEnv(max_steps=10)
    env = SkillEnvWrapper(point, make_tiny_library(point.observation_space, point.action_space, n_skills=2))
    for method, per_skill_args, floor in (("extract", True, None), ("single", False, 1e-3)):
        model, _ = build_model(method, env, config, seed=0, dataset_path=None)
        assert model.per_skill_args is per_skill_args, method
        assert model.skill_ratio_floor == floor, method


def test_a_config_over_a_config_with_variants_keeps_its_own(tmp_path):
    # base -> mid (dataset setting, variant a) -> top (variant b): top has mid's dataset setting and b, not a
    (tmp_path / "base.yaml").write_text(TINY_CONFIG)
    (tmp_path / "mid.yaml").write_text("base_config: base.yaml\ndataset: {short_retreats: 0.5}\nvariants:\n"
                                       "  a: {base: extract, algo: {gamma: 0.9}}\n")
    (tmp_path / "top.yaml").write_text("base_config: mid.yaml\ndataset: {finish_last_plan: true}\nvariants:\n"
                                       "  b: {base: extract, algo: {gamma: 0.95}}\n")
    top = load_config(tmp_path / "top.yaml")
    assert top["variants"] == {"b": "extract"} and "a" not in top and top["b"]["algo"]["gamma"] == 0.95
    assert top["dataset"]["short_retreats"] == 0.5 and top["dataset"]["finish_last_plan"] is True
    assert load_config(tmp_path / "mid.yaml")["dataset"]["finish_last_plan"] is False


def test_variants_run_into_their_own_table_on_the_base_library(tmp_path):
    (tmp_path / "base.yaml").write_text(TINY_CONFIG)
    config = tmp_path / "ablations.yaml"
    config.write_text("base_config: base.yaml\nvariants:\n  thr: {base: extract, wrapper: {max_skill_len: 2}}\n")
    out = tmp_path / "results"
    _run("--methods", "extract,thr", "--env-steps", "40", "--seeds", "0", "--eval-every", "40", "--eval-episodes", "1",
         "--jobs", "1", "--out", str(out), "--config", str(config), "--table", "ablations")
    assert not (out / "kitchen.csv").exists()
    rows = _rows(out / "ablations.csv")
    assert sorted((r["method"], int(r["env_steps"])) for r in rows) == [("extract", 0), ("extract", 40), ("thr", 0),
                                                                         ("thr", 40)]
    assert len(list((out / "cache").glob("library_*"))) == 1  # the variant reuses its base's library
    # the wrapper's keyword arguments reach it: skills cut at 2 steps make many more decisions in the same env steps
    from stable_baselines3.common.save_util import load_from_pkl

    decisions = {m: load_from_pkl(next(run_dir(out / "cache", "ablations", m, 0).glob("buffer_*.pkl"))).size()
                 for m in ("extract", "thr")}
    assert decisions["thr"] >= 20 and decisions["thr"] > 2 * decisions["extract"], decisions
    write_report(out, "ablations")
    assert "| thr | 1 |" in (out / "ablations.md").read_text()

    # policy_trace.py on the trained model: one record per decision, grouped by stage
    trace = _load_script("policy_trace.py")
    extract_run = run_dir(out / "cache", "ablations", "extract", 0)
    model, library = str(next(extract_run.glob("model_*.zip"))), str(next((out / "cache").glob("library_*/final_library")))
    log = _run_script("policy_trace.py", "--model", model, "--library", library, "--episodes", "2",
                      "--max-episode-steps", "12", "--json", str(tmp_path / "trace.json"))
    import json

    saved = json.loads((tmp_path / "trace.json").read_text())
    assert saved["summary"]["episodes"] == 2 and '"stages"' in log
    for episode in saved["episodes"]:
        assert sum(d["steps"] for d in episode["decisions"]) == 12  # the time limit, in env steps
        assert all(1 <= d["steps"] <= 10 and len(d["q"]) == 2 and 0 < d["pi"] <= 1 for d in episode["decisions"])
    stage0 = trace.summarise(saved["episodes"], 2)["stages"][0]
    assert stage0["decisions"] == sum(len(e["decisions"]) for e in saved["episodes"])

    # stage_probe.py from the model's own states: at stage 0 that is the start; its policy is one of the probes
    probe = _load_script("stage_probe.py").probe(library, stage=0, starts=1, trials=2, decisions=1, model_path=model)
    assert probe["starts"] == 1
    assert set(probe["probes"]) == {"expert", "priors", "priors, mean z", "skill 0", "skill 1", "policy"}
    assert all(len(p["per_start"]) == 1 and 0.0 <= p["rate"] <= 1.0 for p in probe["probes"].values())
    assert probe["steps_used"] == [0]  # stage 0 is where the episode begins
    chain = _load_script("stage_probe.py").probe(library, stage=0, starts=1, trials=1, decisions=1, model_path=model,
                                                 subtasks=2, skills=False)
    assert set(chain["probes"]) == {"expert", "priors", "priors, mean z", "policy"}
    assert chain["subtasks"] == ["microwave", "kettle"]
    # one skill of at most 10 steps cannot do two subtasks
    assert all(p["rate"] == 0.0 for name, p in chain["probes"].items() if name != "expert")


def test_csv_survives_a_cut_line_and_rejects_foreign_files(tmp_path):
    path = tmp_path / "kitchen.csv"
    _write(path, [("sac", 0, 0, 0.0, 0)])
    with open(path, "a") as handle:
        handle.write("sac,0,100")  # a crash in the middle of a row
    _write(path, [("sac", 0, 200, 1.0, 10)])
    assert finished(path, "sac", 0) == {0, 200}
    foreign = tmp_path / "other.csv"
    foreign.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a results file"):
        read_rows(foreign)


def test_arguments_are_checked(tmp_path):
    assert milestones(250, 100) == [0, 100, 200, 250]
    assert parse_budgets(300, ["sac=100"], ["extract", "sac"]) == {"extract": 300, "sac": 100}
    with pytest.raises(ValueError, match="METHOD=ENV_STEPS"):
        parse_budgets(300, ["ppo=1"], ["sac"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("sac: {algo: {}, typo: 1}\n")
    with pytest.raises(ValueError, match="unknown keys \\['typo'\\] in section 'sac'"):
        load_config(bad)
    with pytest.raises(FileNotFoundError, match="No benchmark config"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(FileNotFoundError, match="No results"):
        write_report(tmp_path)


def test_a_run_in_progress_is_not_started_twice(tmp_path):
    import fcntl

    sac_run = tmp_path / "runs" / "sac" / "seed0"
    sac_run.mkdir(parents=True)
    task = {"method": "sac", "seed": 0, "config": {"sac": {}, "env": {}}, "csv": str(tmp_path / "kitchen.csv"),
            "run_dir": str(sac_run), "budget": 100, "eval_every": 50, "dataset": "d", "library": None}
    with open(sac_run / ".lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        assert run_one(task).endswith("is running in another process: skipped here")
    assert not (tmp_path / "kitchen.csv").exists() and not (sac_run / "state.json").exists()
