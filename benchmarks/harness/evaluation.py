"""One benchmark run: train one ``(method, seed)`` to each evaluation milestone, checkpoint, evaluate and append its
row to the results CSV; resumable from its last checkpoint (``<out>/cache/runs/<method>/seed<k>/``). The oracle's
run is one evaluation of the scripted expert. With ``final_episodes``, a run at its budget is evaluated once more, with
that many episodes per policy mode, into ``<table>_final.csv``."""

from __future__ import annotations

import fcntl
import json
import os
import time
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from harness.config import SKILL_METHODS, STATE_FORMAT, builtin, milestones, short_hash
from harness.results import FINAL_COLUMNS, append_row, final_path, finished, finished_final


def make_env(method: str, library: str | None, env_cfg: dict[str, Any], seed: int,
             wrapper: dict[str, Any] | None = None) -> Any:
    """A one-env ``DummyVecEnv`` of the kitchen target task with ``Monitor``; skill methods get ``SkillEnvWrapper``
    (with the section's ``wrapper`` keyword arguments, e.g. ``progress_threshold``)."""
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_extract
    from sb3_extract.wrapper import SkillEnvWrapper

    skill = method in SKILL_METHODS
    return make_vec_env(
        sb3_extract.KITCHEN_TARGET_ENV_ID,
        n_envs=1,
        seed=seed,
        env_kwargs={"max_episode_steps": int(env_cfg["max_episode_steps"])},
        wrapper_class=SkillEnvWrapper if skill else None,
        wrapper_kwargs={"library": library, "gamma": float(env_cfg["gamma"]), **(wrapper or {})} if skill else None,
    )


# a run's checkpoint state (the commit point of a checkpoint: written last)
STATE_FILE = "state.json"
# PriorSAC's settings where a config section does not set them: the defaults the rows were measured with, before
# PriorSAC's own changed (per_skill_args: one argument per skill until the single sample; no skill-ratio floor)
HARNESS_PRIOR_SAC_DEFAULTS: dict[str, Any] = {"per_skill_args": True, "skill_ratio_floor": None}


def _algo_class(method: str) -> Any:
    if method in SKILL_METHODS:
        from sb3_extract.algos import PriorSAC

        return PriorSAC
    from stable_baselines3 import SAC

    return SAC


def build_model(method: str, env: Any, config: dict[str, Any], seed: int, dataset_path: str | None) -> tuple[Any, dict]:
    """A fresh model of ``method`` (BC+SAC: cloned on the dataset first) and extra info to keep in the run state."""
    gamma = float(config["env"]["gamma"])
    kwargs = {"seed": seed, "device": "cpu", "verbose": 0, "gamma": gamma, **config[method].get("algo", {})}
    kind = builtin(config, method)
    if kind in SKILL_METHODS:
        from sb3_extract.algos import PriorSAC

        # A run's identity hashes its config section, not PriorSAC's defaults: a new seed of a row measured before a
        # default changed must run as that row's seeds did.
        kwargs = {**HARNESS_PRIOR_SAC_DEFAULTS, **kwargs}
        return PriorSAC("SkillPolicy", env, **kwargs), {}
    if kind == "sac":
        from stable_baselines3 import SAC

        return SAC("MlpPolicy", env, **kwargs), {}
    from sb3_extract.baselines.bc import BCConfig, dataset_pairs, make_bc_sac
    from sb3_extract.offline.datasets import load_minari

    bc_config = BCConfig.from_dict({"seed": seed, **config[method].get("bc", {})})
    start = time.perf_counter()
    observations, actions = dataset_pairs(load_minari(dataset_path))
    model, metrics = make_bc_sac(env, observations, actions, bc_config, **kwargs)
    return model, {"bc": {**metrics, "seconds": time.perf_counter() - start, "pairs": int(len(actions))}}


def evaluate(model: Any, env: Any, episodes: int) -> dict[str, float]:
    """Mean and std of the undiscounted return, deterministic and stochastic, over ``episodes`` episodes each."""
    from sb3_extract.evaluation import evaluate_returns

    result = {}
    for name, deterministic in (("det", True), ("sto", False)):
        scores = evaluate_returns(model, env, episodes, deterministic=deterministic)
        result[name], result[name + "_std"] = scores["mean"], scores["std"]
    return result


def score_cells(scores: dict[str, float]) -> dict[str, str]:
    """The return columns of a results row from :func:`evaluate`'s scores."""
    return {"return": f"{scores['det']:.4f}", "return_stochastic": f"{scores['sto']:.4f}",
            "return_std": f"{scores['det_std']:.4f}", "return_stochastic_std": f"{scores['sto_std']:.4f}"}


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def save_checkpoint(run_dir: Path, model: Any, state: dict[str, Any], milestone: int,
                    keep: Collection[int] = ()) -> dict[str, Any]:
    """Model + replay buffer under names carrying the milestone, then ``state.json`` (the commit point), then
    the older files are removed: a crash at any moment leaves one complete checkpoint. The models of the milestones
    in ``keep`` stay (``run.py --final-at``: evaluated once more after the run moved on)."""
    model_name, buffer_name = f"model_{milestone}.zip", f"buffer_{milestone}.pkl"
    model.save(run_dir / f"tmp_{model_name}")
    os.replace(run_dir / f"tmp_{model_name}", run_dir / model_name)
    model.save_replay_buffer(run_dir / f"tmp_{buffer_name}")
    os.replace(run_dir / f"tmp_{buffer_name}", run_dir / buffer_name)
    state = {**state, "milestone": milestone, "env_steps": int(model.num_timesteps), "model": model_name,
             "buffer": buffer_name}
    _write_json(run_dir / STATE_FILE, state)
    kept = {model_name, buffer_name, *(f"model_{m}.zip" for m in keep)}
    for old in list(run_dir.glob("model_*.zip")) + list(run_dir.glob("buffer_*.pkl")):
        if old.name not in kept:
            old.unlink()
    return state


#: env seeds of the evaluations: ``10_000 + seed`` at the milestones, ``20_000 + seed`` for the final one (other starts)
EVAL_SEED_OFFSET, FINAL_SEED_OFFSET = 10_000, 20_000
ORACLE_EPISODES = 20  # the expert is cheap to run: more episodes than the learners get


def evaluate_oracle(config: dict[str, Any], seed: int) -> dict[str, float]:
    """The ceiling: the scripted expert on the target task from the env's own start, as the learners see it.

    "Deterministic" is the expert without action noise, "stochastic" with the dataset's noise (0.03); both randomise
    their plans as the dataset does. Episodes use seeds ``10_000 + 100 * seed + i``.
    """
    import gymnasium as gym

    import sb3_extract
    from sb3_extract.envs.experts import run_expert
    from sb3_extract.envs.kitchen import TARGET_TASKS

    steps = int(config["env"]["max_episode_steps"])
    env = gym.make(sb3_extract.KITCHEN_TARGET_ENV_ID, max_episode_steps=steps)
    result = {}
    try:
        for name, noise in (("det", 0.0), ("sto", 0.03)):
            returns = [run_expert(env, TARGET_TASKS, seed=10_000 + 100 * seed + i, max_steps=steps, perturb=False,
                                  action_noise=noise)["return"] for i in range(ORACLE_EPISODES)]
            result[name], result[name + "_std"] = float(np.mean(returns)), float(np.std(returns))
    finally:
        env.close()
    return result


def run_oracle(task: dict[str, Any]) -> str:
    """The oracle's one row (``env_steps`` 0: it does not learn)."""
    method, seed, csv_path = task["method"], int(task["seed"]), Path(task["csv"])
    if 0 in finished(csv_path, method, seed):
        return f"[oracle seed {seed}] already in {csv_path}: skipped"
    start = time.perf_counter()
    scores = evaluate_oracle(task["config"], seed)
    append_row(csv_path, {
        "method": method, "seed": seed, "env_steps": 0, **score_cells(scores), "actual_env_steps": 0, "train_wall_s": "0.0",
        "train_env_steps_per_s": "nan", "eval_wall_s": f"{time.perf_counter() - start:.1f}",
        "config": short_hash([method, task["config"]["env"], ORACLE_EPISODES]),
    })
    return f"[oracle seed {seed}] return {scores['det']:.2f} (no noise) {scores['sto']:.2f} (noise 0.03)"


def run_one(task: dict[str, Any]) -> str:
    """Train and evaluate one ``(method, seed)`` up to its budget, resuming from its checkpoint; returns a summary."""
    import torch as th

    os.environ.setdefault("MUJOCO_GL", "egl")
    th.set_num_threads(1)
    if task["method"] == "oracle":
        return run_oracle(task)
    method, seed, config = task["method"], int(task["seed"]), task["config"]
    csv_path, run_dir = Path(task["csv"]), Path(task["run_dir"])
    points = milestones(int(task["budget"]), int(task["eval_every"]))
    done = finished(csv_path, method, seed)
    todo = [m for m in points if m not in done]
    tag = f"[{method} seed {seed}]"
    episodes = int(task.get("final_episodes") or 0)
    final_points = final_milestones(task, points) if episodes > 0 else []
    final_todo = [m for m in final_points if not finished_final(final_path(csv_path), method, seed, m, episodes)]
    if not todo and not final_todo:
        return f"{tag} all {len(points)} evaluations already in {csv_path}: skipped"
    identity = short_hash([method, config[method], config["env"], task["dataset"], task.get("library")])
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = open(run_dir / ".lock", "w")  # one process per run, even across concurrent sweeps
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return f"{tag} is running in another process: skipped here"
    try:
        summary = _train_and_evaluate(task, method, seed, config, csv_path, run_dir, points, tag, identity)
        for milestone in final_todo:  # those the training loop has not evaluated on its way (a rerun, a time limit)
            if not finished_final(final_path(csv_path), method, seed, milestone, episodes):
                summary += "\n" + _final_evaluation(task, method, seed, config, csv_path, run_dir, milestone, tag,
                                                     identity)
        return summary
    finally:
        lock.close()


def _run_env(task: dict[str, Any], config: dict[str, Any], method: str, env_seed: int) -> Any:
    """The env of one run of ``method`` (its library and ``wrapper`` settings), seeded ``env_seed``."""
    return make_env(builtin(config, method), task.get("library"), config["env"], env_seed,
                    config[method].get("wrapper"))


def _checked_state(run_dir: Path, identity: str, tag: str) -> dict[str, Any] | None:
    """The run's checkpoint state (None before its first checkpoint); refuses one made with other settings."""
    state_path = run_dir / STATE_FILE
    if not state_path.exists():
        return None
    state = json.loads(state_path.read_text())
    if state.get("config") != identity:
        raise ValueError(
            f"{tag} the checkpoint in {run_dir} was made with other settings (config {state.get('config')}, now "
            f"{identity}): use another --out, or delete {run_dir} and this run's rows to restart it"
        )
    return state


def final_milestones(task: dict[str, Any], points: list[int]) -> list[int]:
    """The milestones a run gets a final evaluation at: its budget, and those of ``task["final_at"]`` it passes."""
    return sorted({points[-1], *(int(m) for m in task.get("final_at") or () if int(m) in points)})


def _final_evaluation(task: dict[str, Any], method: str, seed: int, config: dict[str, Any], csv_path: Path,
                      run_dir: Path, milestone: int, tag: str, identity: str) -> str:
    """Evaluate the run's model at ``milestone`` (its budget, or one ``--final-at`` kept) with
    ``task["final_episodes"]`` episodes per policy mode, on an env seeded ``FINAL_SEED_OFFSET + seed`` (starts the
    milestone evaluations never saw); one row in ``<table>_final.csv``.

    A milestone's few episodes move a seed's mean by a subtask or more between neighbouring evaluations; this one
    measures where the run was with as many episodes as asked for."""
    episodes = int(task["final_episodes"])
    state = _checked_state(run_dir, identity, tag) or {}
    model_path = run_dir / f"model_{milestone}.zip"
    missing = (f"{tag} no final evaluation at {milestone} env steps: its checkpoint is at "
               f"{state.get('milestone', 'no')} env steps")
    if state.get("milestone", -1) < milestone:
        return missing
    if not model_path.exists():
        return missing + " and no model was kept there (--final-at)"
    env = _run_env(task, config, method, FINAL_SEED_OFFSET + seed)
    try:
        model = _algo_class(builtin(config, method)).load(model_path, env=env, device="cpu")
        start = time.perf_counter()
        scores = evaluate(model, env, episodes)
        wall = time.perf_counter() - start
    finally:
        env.close()
    append_row(final_path(csv_path), {
        "method": method, "seed": seed, "env_steps": milestone, **score_cells(scores), "episodes": episodes,
        "eval_wall_s": f"{wall:.1f}",
        "config": identity,
    }, columns=FINAL_COLUMNS)
    return (f"{tag} final evaluation at {milestone} env steps, {episodes} episodes: return {scores['det']:.2f} "
            f"(deterministic) {scores['sto']:.2f} (stochastic)")


def _train_and_evaluate(task: dict[str, Any], method: str, seed: int, config: dict[str, Any], csv_path: Path,
                        run_dir: Path, points: list[int], tag: str, identity: str) -> str:
    """The body of :func:`run_one`, under the run's lock."""
    todo = [m for m in points if m not in finished(csv_path, method, seed)]  # re-read: another process may have run
    if not todo:
        return f"{tag} all {len(points)} evaluations already in {csv_path}: skipped"
    train_env = _run_env(task, config, method, seed)
    eval_env = _run_env(task, config, method, EVAL_SEED_OFFSET + seed)
    try:
        return _run_milestones(task, method, seed, config, csv_path, run_dir, points, todo, tag, identity,
                               train_env, eval_env)
    finally:
        train_env.close()
        eval_env.close()


def _run_milestones(task: dict[str, Any], method: str, seed: int, config: dict[str, Any], csv_path: Path,
                    run_dir: Path, points: list[int], todo: list[int], tag: str, identity: str, train_env: Any,
                    eval_env: Any) -> str:
    """Load or build the model, then train to each milestone, checkpoint and evaluate."""
    state_path = run_dir / STATE_FILE
    algo = _algo_class(builtin(config, method))
    state = _checked_state(run_dir, identity, tag)
    if state is not None:
        model = algo.load(run_dir / state["model"], env=train_env, device="cpu")
        model.load_replay_buffer(run_dir / state["buffer"])
        model._last_obs = None  # the env was rebuilt: learn() must reset it
        print(f"{tag} resuming from {state['env_steps']} env steps", flush=True)
    else:
        model, extra = build_model(method, train_env, config, seed, task["dataset"])
        state = {"format": STATE_FORMAT, "config": identity, "method": method, "seed": seed,
                 "train_wall_s": 0.0, "eval_wall_s": 0.0, "milestone": -1, **extra}
        if "bc" in extra:
            print(f"{tag} behaviour cloning: action MSE {extra['bc']['mean_mse_before']:.4f} -> "
                  f"{extra['bc']['mean_mse']:.4f} in {extra['bc']['seconds']:.0f} s", flush=True)
    deadline = float(task.get("deadline") or 0.0)
    last_chunk_s = 0.0
    finals = final_milestones(task, points) if int(task.get("final_episodes") or 0) > 0 else []
    for point in points:
        if point > max(todo):
            break
        if point < state["milestone"] or (point == state["milestone"] and point not in todo):
            continue  # behind the checkpoint
        if model.num_timesteps < point:
            # the chunk's expected duration: the last one, else the run's mean speed so far (after a resume)
            expected = last_chunk_s or (point - model.num_timesteps) * state["train_wall_s"] / max(model.num_timesteps, 1)
            if deadline and time.time() + expected > deadline:
                return f"{tag} stopped at {model.num_timesteps} env steps (time limit); rerun to resume"
            start = time.perf_counter()
            model.learn(point - model.num_timesteps, reset_num_timesteps=False)
            last_chunk_s = time.perf_counter() - start
            state["train_wall_s"] += last_chunk_s
        if point != state["milestone"]:
            state = save_checkpoint(run_dir, model, state, point, keep=finals)
            if point in finals[:-1] and not finished_final(final_path(csv_path), method, seed, point,
                                                            int(task["final_episodes"])):
                # an earlier milestone's final evaluation now, not only once the run ends
                print(_final_evaluation(task, method, seed, config, csv_path, run_dir, point, tag, identity), flush=True)
        if point in todo:
            start = time.perf_counter()
            scores = evaluate(model, eval_env, int(task["eval_episodes"]))
            state["eval_wall_s"] += time.perf_counter() - start
            _write_json(state_path, state)
            steps = int(model.num_timesteps)
            speed = steps / state["train_wall_s"] if state["train_wall_s"] > 0 else float("nan")
            append_row(csv_path, {
                "method": method, "seed": seed, "env_steps": point, **score_cells(scores), "actual_env_steps": steps,
                "train_wall_s": f"{state['train_wall_s']:.1f}", "train_env_steps_per_s": f"{speed:.1f}",
                "eval_wall_s": f"{state['eval_wall_s']:.1f}", "config": identity,
            })
            print(f"{tag} {point} env steps: return {scores['det']:.2f} (deterministic) {scores['sto']:.2f} "
                  f"(stochastic), {speed:.0f} env steps/s", flush=True)
    return f"{tag} finished {points[-1]} env steps"
