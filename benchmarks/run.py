#!/usr/bin/env python
"""Kitchen benchmark: EXTRACT vs SPiRL vs flat SAC vs BC+SAC on the same scripted dataset, measured in env steps.

``extract_cl`` and ``spirl_cl`` are their closed-loop variants: the same settings with a decoder that sees the state
at every step (``pretrain.decoder: closed_loop``), unless the config gives them sections of their own. ``oracle``
is the ceiling: the scripted expert on the target task from the env's start (one row at 0 env steps, 20 episodes
without and 20 with the dataset's action noise). ``sac`` and ``oracle`` need no dataset: alone, they build none.

Run a sweep (method x seed), evaluating every ``--eval-every`` environment steps::

    python benchmarks/run.py --methods extract,spirl,sac,bc_sac --seeds 0,1,2 --env-steps 300000 \\
        --eval-every 10000 --eval-episodes 5 [--dataset PATH] [--out benchmarks/results] [--jobs 2]
    python benchmarks/run.py report [--out benchmarks/results]

Each evaluation runs ``--eval-episodes`` episodes with the deterministic policy and as many with the stochastic one
and appends one row to ``<out>/kitchen.csv``::

    method,seed,env_steps,return,return_stochastic,return_std,return_stochastic_std,actual_env_steps,
    train_wall_s,train_env_steps_per_s,eval_wall_s,config

``env_steps`` is the evaluation milestone (0, E, 2E, ...); ``actual_env_steps`` the model's counter (a skill can
overshoot a milestone by up to its length); ``return`` is the deterministic mean undiscounted return (0..4);
``train_wall_s`` is the cumulative wall-clock of ``learn()`` (evaluations, checkpoints and the offline stages
excluded); ``config`` a hash of the method's settings.

Resuming: rows already in the CSV (same method, seed, milestone) are never recomputed; after every evaluation a run
saves its model and replay buffer (``<out>/cache/runs/<method>/seed<k>/``), so an interrupted run resumes from its
last evaluation (the episode in progress is dropped). Shared artifacts are built once, in the parent process, and
cached under ``<out>/cache``: the dataset, the EXTRACT extraction and the EXTRACT and SPiRL libraries.

Ablations: a config's ``variants`` section adds methods that are a built-in method's section with some keys merged
over it (``extract_kl_sum: {base: extract, algo: {kl_reduction: sum}}``); ``base_config: kitchen.yaml`` takes the
other sections from another file, and ``--table ablations`` writes ``<out>/ablations.csv`` (and ``report --table``
its plot and table). Variants that keep their base's ``pretrain``, ``cluster`` and ``embedder`` reuse its library::

    python benchmarks/run.py --config benchmarks/configs/ablations.yaml --table ablations \\
        --methods extract_kl_sum,extract_smdp --seeds 0 --env-steps 150000

``report`` writes ``<out>/kitchen.png`` (mean +- std over seeds vs env steps, deterministic and stochastic panels)
and ``<out>/kitchen.md`` (returns at 100k/300k/1M env steps, env steps to reach returns 1, 2, 3, training
wall-clock and env steps/s).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import fcntl
import hashlib
import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # `python benchmarks/run.py` from a checkout without an install
    sys.path.insert(0, str(REPO))

METHODS = ("extract", "spirl", "sac", "bc_sac", "extract_cl", "spirl_cl", "oracle")
SKILL_METHODS = ("extract", "spirl", "extract_cl", "spirl_cl")
#: closed-loop variants: the base method's section with a closed-loop decoder (a section of their own overrides it)
CLOSED_LOOP = {"extract_cl": "extract", "spirl_cl": "spirl"}
TASK = "kitchen"
CSV_COLUMNS = [
    "method", "seed", "env_steps", "return", "return_stochastic", "return_std", "return_stochastic_std",
    "actual_env_steps", "train_wall_s", "train_env_steps_per_s", "eval_wall_s", "config",
]
DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "kitchen.yaml"
#: the keys each config section may have (sub-dicts are checked by their own dataclasses / constructors)
SECTION_KEYS: dict[str, set[str]] = {
    "dataset": {"episodes", "seed", "workers", "max_steps"},
    "env": {"max_episode_steps", "gamma"},
    "extract": {"embedder", "cluster", "pretrain", "algo", "wrapper"},
    "spirl": {"horizon", "pretrain", "algo", "wrapper"},
    "sac": {"algo"},
    "bc_sac": {"bc", "algo"},
    "extract_cl": {"embedder", "cluster", "pretrain", "algo", "wrapper"},
    "spirl_cl": {"horizon", "pretrain", "algo", "wrapper"},
    "variants": set(),  # any names: see load_config
}
REPORT_STEPS = (100_000, 300_000, 1_000_000)
REPORT_RETURNS = (1.0, 2.0, 3.0)
STATE_FORMAT = "sb3-extract-bench-run/1"


# ---------------------------------------------------------------------------------------------------- config
def load_config(path: str | os.PathLike) -> dict[str, Any]:
    """Read the YAML settings; unknown sections or keys raise ``ValueError``."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No benchmark config at {path}; see {DEFAULT_CONFIG} for the format")
    config = yaml.safe_load(path.read_text()) or {}
    if "base_config" in config:  # another settings file under this one: its sections, with this file's keys on top
        base_path = path.parent / str(config.pop("base_config"))
        base = load_config(base_path)
        base.pop("variants")
        for name in CLOSED_LOOP:  # derived again below from the merged sections unless this file sets them
            base.pop(name)
        config = {**base, **{k: {**base.get(k, {}), **(v or {})} if k in base else v for k, v in config.items()}}
    unknown = sorted(set(config) - set(SECTION_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown sections {unknown}; known: {sorted(SECTION_KEYS)}")
    for section, keys in SECTION_KEYS.items():
        config.setdefault(section, {})
        if section == "variants":
            continue
        bad = sorted(set(config[section]) - keys)
        if bad:
            raise ValueError(f"{path}: unknown keys {bad} in section {section!r}; known: {sorted(keys)}")
    for variant, base in CLOSED_LOOP.items():
        if not config[variant]:
            section = json.loads(json.dumps(config[base]))  # a deep copy
            section["pretrain"] = {**section.get("pretrain", {}), "decoder": "closed_loop"}
            config[variant] = section
    config["variants"] = _resolve_variants(path, config)
    config["dataset"] = {"episodes": 600, "seed": 0, "workers": 2, "max_steps": 450, **config["dataset"]}
    config["env"] = {"max_episode_steps": 280, "gamma": 0.99, **config["env"]}
    return config


def _resolve_variants(path: Path, config: dict[str, Any]) -> dict[str, str]:
    """Add each ``variants`` entry as a method section of its own; return ``{variant: built-in method}``.

    A variant (for ablations) is ``name: {base: METHOD, <keys of METHOD's section>}``: the base's section with the
    given sub-dicts merged over it (``algo: {kl_reduction: sum}`` changes one argument and keeps the others). A variant
    whose ``pretrain``/``cluster``/``embedder`` equal its base's reuses the base's cached library.
    """
    variants = config.pop("variants") or {}
    if not isinstance(variants, dict):
        raise ValueError(f"{path}: variants must map names to sections, got {type(variants).__name__}")
    bases = {}
    for name, spec in variants.items():
        spec = dict(spec or {})
        base = spec.pop("base", None)
        if name in SECTION_KEYS or name == "oracle":
            raise ValueError(f"{path}: variant name {name!r} is taken by a built-in section; choose another")
        if base not in METHODS or base == "oracle":
            raise ValueError(f"{path}: variant {name!r} needs base: one of {[m for m in METHODS if m != 'oracle']}, "
                             f"got {base!r}")
        bad = sorted(set(spec) - SECTION_KEYS[base])
        if bad:
            raise ValueError(f"{path}: unknown keys {bad} in variant {name!r} of {base!r}; "
                             f"known: {sorted(SECTION_KEYS[base])}")
        section = json.loads(json.dumps(config[base]))
        for key, value in spec.items():
            section[key] = {**section.get(key, {}), **value} if isinstance(value, dict) else value
        config[name] = section
        bases[name] = base
    return bases


def builtin(config: dict[str, Any], method: str) -> str:
    """The built-in method a (possibly variant) method runs as."""
    return config.get("variants", {}).get(method, method)


def short_hash(obj: Any) -> str:
    """Stable 10-hex-digit hash of a JSON-serialisable object (cache keys, run identity)."""
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:10]


def parse_budgets(default: int, overrides: list[str], methods: list[str], known: Any = METHODS) -> dict[str, int]:
    """``--env-steps N`` for every method, ``--budget method=N`` (repeatable) for some."""
    budgets = {m: int(default) for m in methods}
    for item in overrides:
        name, sep, value = item.partition("=")
        if not sep or name not in known:
            raise ValueError(f"--budget takes METHOD=ENV_STEPS with METHOD in {tuple(known)}, got {item!r}")
        budgets[name] = int(value)
    if any(b <= 0 for b in budgets.values()):
        raise ValueError(f"env-step budgets must be positive, got {budgets}")
    return budgets


def milestones(budget: int, every: int) -> list[int]:
    """Evaluation points ``0, E, 2E, ...`` and the budget itself."""
    points = list(range(0, budget + 1, every))
    if points[-1] != budget:
        points.append(budget)
    return points


# ---------------------------------------------------------------------------------------------------- shared stages
def prepare_dataset(cache: Path, config: dict[str, Any], dataset_arg: str | None) -> Path:
    """The dataset folder: ``--dataset`` if given, else a scripted dataset generated once under the cache."""
    from sb3_extract.envs import kitchen_data

    if dataset_arg:
        path = Path(dataset_arg)
        kitchen_data.load_kitchen_dataset(path)  # FileNotFoundError / ValueError naming the problem
        return path
    spec = config["dataset"]
    # the generator's version and settings are in the key: a changed expert never reuses data made by an older one
    generator = kitchen_data.generator_config(max_steps=int(spec["max_steps"]))
    path = cache / f"dataset_e{spec['episodes']}_s{spec['seed']}_g{short_hash(generator)}"
    if path.exists():
        kitchen_data.load_kitchen_dataset(path)
        return path
    print(f"generating {spec['episodes']} scripted kitchen episodes into {path}", flush=True)
    kitchen_data.generate_kitchen_dataset(path, episodes=int(spec["episodes"]), seed=int(spec["seed"]),
                                          workers=int(spec["workers"]), max_steps=int(spec["max_steps"]))
    return path


def _pretrain_config(section: dict[str, Any]) -> Any:
    from sb3_extract.offline.pretrain import PretrainConfig

    # quiet by default: the harness prints its own progress
    return PretrainConfig.from_dict({"progress_bar": False, "tensorboard": False, **section.get("pretrain", {})})


def _finish_library(run_dir: Path, library: Any) -> Path:
    final = run_dir / "final_library"
    library.save(final)
    return final


def build_extract_library(cache: Path, dataset_path: Path, config: dict[str, Any], method: str = "extract") -> Path:
    """EXTRACT (or ``extract_cl``): embed, cluster, segment (cached extraction), then pretrain the K-skill library
    (cached)."""
    from sb3_extract.offline.cluster import ClusterConfig, extract_skills
    from sb3_extract.offline.datasets import load_minari
    from sb3_extract.offline.embed import embed_dataset, make_embedder
    from sb3_extract.offline.extraction_io import load_extraction, save_extraction
    from sb3_extract.offline.pretrain import pretrain_library

    section = config[method]
    embedder_name = section.get("embedder", "state")
    cluster = ClusterConfig.from_dict(section.get("cluster", {}))
    pretrain = _pretrain_config(section)
    key = short_hash([str(dataset_path.resolve()), embedder_name, cluster.to_dict()])
    run_dir = cache / f"library_{builtin(config, method)}_{short_hash([key, pretrain.to_dict()])}"
    if (run_dir / "final_library").exists():
        return run_dir / "final_library"
    dataset = load_minari(dataset_path)
    folder = cache / f"extraction_{key}"
    if (folder / "extraction.json").exists():
        extraction = load_extraction(folder)[0]
    else:
        print(f"extracting skills ({embedder_name} embeddings, K={cluster.n_skills}) into {folder}", flush=True)
        embeddings = embed_dataset(dataset, make_embedder(embedder_name), cache_dir=cache / "embeddings", progress=False)
        extraction = extract_skills(embeddings, cluster)
        save_extraction(extraction, folder, {"dataset": str(dataset_path), "embedder": {"name": embedder_name}})
    print(f"pretraining the {method} library in {run_dir}", flush=True)
    resume = run_dir.exists() and any((run_dir / "checkpoints").glob("*.pt"))
    library = pretrain_library(dataset, extraction, pretrain, out_dir=run_dir, resume=resume,
                               embedder={"name": embedder_name}, action_low=-np.ones(9), action_high=np.ones(9))
    return _finish_library(run_dir, library)


def build_spirl_library(cache: Path, dataset_path: Path, config: dict[str, Any], method: str = "spirl") -> Path:
    """SPiRL (or ``spirl_cl``): fixed-length one-skill segments, same pretraining loop and networks (cached)."""
    from sb3_extract.baselines.spirl import SPIRL_HORIZON, pretrain_spirl_library
    from sb3_extract.offline.datasets import load_minari

    section = config[method]
    horizon = int(section.get("horizon", SPIRL_HORIZON))
    pretrain = _pretrain_config({"pretrain": {"z_dim": 10, "max_len": horizon, "use_progress": False,
                                              **section.get("pretrain", {})}})
    if pretrain.max_len != horizon:
        raise ValueError(f"spirl.pretrain.max_len ({pretrain.max_len}) must equal spirl.horizon ({horizon})")
    # one skill: the skill prior's loss is identically 0, so its settings are not part of the library's identity
    key = {k: v for k, v in pretrain.to_dict().items() if k != "skill_prior_smoothing"}
    run_dir = cache / f"library_{builtin(config, method)}_{short_hash([str(dataset_path.resolve()), horizon, key])}"
    if (run_dir / "final_library").exists():
        return run_dir / "final_library"
    print(f"pretraining the {method} library (H={horizon}) in {run_dir}", flush=True)
    dataset = load_minari(dataset_path)
    resume = run_dir.exists() and any((run_dir / "checkpoints").glob("*.pt"))
    library = pretrain_spirl_library(dataset, run_dir, pretrain, resume=resume,
                                     action_low=-np.ones(9), action_high=np.ones(9))
    return _finish_library(run_dir, library)


# ---------------------------------------------------------------------------------------------------- CSV
def read_rows(path: Path) -> list[dict[str, str]]:
    """Rows of the results CSV (complete rows only: a line cut by a crash is ignored)."""
    if not path.exists():
        return []
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None:
            return []
        missing = [c for c in CSV_COLUMNS[:4] if c not in reader.fieldnames]
        if missing:
            raise ValueError(f"{path} lacks the columns {missing}: it is not a results file of this harness")
        return [row for row in reader if all(row.get(c) not in (None, "") for c in CSV_COLUMNS[:4])]


def finished(path: Path, method: str, seed: int) -> set[int]:
    """Milestones already evaluated for ``(method, seed)``."""
    return {int(r["env_steps"]) for r in read_rows(path) if r["method"] == method and int(r["seed"]) == seed}


def append_row(path: Path, row: dict[str, Any]) -> None:
    """Append one row under an exclusive lock (two runs share the file); writes the header into a new file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        new = not path.exists() or path.stat().st_size == 0
        if not new:
            with open(path, "rb") as handle:  # a line cut by a crash must not swallow this row
                handle.seek(-1, os.SEEK_END)
                needs_newline = handle.read(1) != b"\n"
        with open(path, "a", newline="") as handle:
            if not new and needs_newline:
                handle.write("\n")
            writer = csv.DictWriter(handle, fieldnames=CSV_COLUMNS)
            if new:
                writer.writeheader()
            writer.writerow(row)
            handle.flush()
            os.fsync(handle.fileno())


# ---------------------------------------------------------------------------------------------------- one run
def make_env(method: str, library: str | None, env_cfg: dict[str, Any], seed: int,
             wrapper: dict[str, Any] | None = None) -> Any:
    """A one-env ``DummyVecEnv`` of the kitchen target task with ``Monitor``; skill methods get ``SkillEnvWrapper``
    (with the section's ``wrapper`` keyword arguments, e.g. ``progress_threshold``)."""
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_extract
    from sb3_extract.envs.wrapper import SkillEnvWrapper

    skill = method in SKILL_METHODS
    return make_vec_env(
        sb3_extract.KITCHEN_TARGET_ENV_ID,
        n_envs=1,
        seed=seed,
        env_kwargs={"max_episode_steps": int(env_cfg["max_episode_steps"])},
        wrapper_class=SkillEnvWrapper if skill else None,
        wrapper_kwargs={"library": library, "gamma": float(env_cfg["gamma"]), **(wrapper or {})} if skill else None,
    )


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
    from stable_baselines3.common.evaluation import evaluate_policy

    result = {}
    for name, deterministic in (("det", True), ("sto", False)):
        returns, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=deterministic,
                                     return_episode_rewards=True, warn=False)
        result[name] = float(np.mean(returns))
        result[name + "_std"] = float(np.std(returns))
    return result


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def save_checkpoint(run_dir: Path, model: Any, state: dict[str, Any], milestone: int) -> dict[str, Any]:
    """Model + replay buffer under names carrying the milestone, then ``state.json`` (the commit point), then
    the older files are removed: a crash at any moment leaves one complete checkpoint."""
    model_name, buffer_name = f"model_{milestone}.zip", f"buffer_{milestone}.pkl"
    model.save(run_dir / f"tmp_{model_name}")
    os.replace(run_dir / f"tmp_{model_name}", run_dir / model_name)
    model.save_replay_buffer(run_dir / f"tmp_{buffer_name}")
    os.replace(run_dir / f"tmp_{buffer_name}", run_dir / buffer_name)
    state = {**state, "milestone": milestone, "env_steps": int(model.num_timesteps), "model": model_name,
             "buffer": buffer_name}
    _write_json(run_dir / "state.json", state)
    for old in list(run_dir.glob("model_*.zip")) + list(run_dir.glob("buffer_*.pkl")):
        if old.name not in (model_name, buffer_name):
            old.unlink()
    return state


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
        "method": method, "seed": seed, "env_steps": 0, "return": f"{scores['det']:.4f}",
        "return_stochastic": f"{scores['sto']:.4f}", "return_std": f"{scores['det_std']:.4f}",
        "return_stochastic_std": f"{scores['sto_std']:.4f}", "actual_env_steps": 0, "train_wall_s": "0.0",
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
    if not todo:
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
        return _train_and_evaluate(task, method, seed, config, csv_path, run_dir, points, tag, identity)
    finally:
        lock.close()


def _train_and_evaluate(task: dict[str, Any], method: str, seed: int, config: dict[str, Any], csv_path: Path,
                        run_dir: Path, points: list[int], tag: str, identity: str) -> str:
    """The body of :func:`run_one`, under the run's lock."""
    todo = [m for m in points if m not in finished(csv_path, method, seed)]  # re-read: another process may have run
    if not todo:
        return f"{tag} all {len(points)} evaluations already in {csv_path}: skipped"
    kind, wrapper = builtin(config, method), config[method].get("wrapper")
    train_env = make_env(kind, task.get("library"), config["env"], seed, wrapper)
    eval_env = make_env(kind, task.get("library"), config["env"], 10_000 + seed, wrapper)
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
    state_path = run_dir / "state.json"
    algo = _algo_class(builtin(config, method))
    if state_path.exists():
        state = json.loads(state_path.read_text())
        if state.get("config") != identity:
            raise ValueError(
                f"{tag} the checkpoint in {run_dir} was made with other settings (config {state.get('config')}, now "
                f"{identity}): use another --out, or delete {run_dir} and this run's rows to restart it"
            )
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
            state = save_checkpoint(run_dir, model, state, point)
        if point in todo:
            start = time.perf_counter()
            scores = evaluate(model, eval_env, int(task["eval_episodes"]))
            state["eval_wall_s"] += time.perf_counter() - start
            _write_json(state_path, state)
            steps = int(model.num_timesteps)
            speed = steps / state["train_wall_s"] if state["train_wall_s"] > 0 else float("nan")
            append_row(csv_path, {
                "method": method, "seed": seed, "env_steps": point, "return": f"{scores['det']:.4f}",
                "return_stochastic": f"{scores['sto']:.4f}", "return_std": f"{scores['det_std']:.4f}",
                "return_stochastic_std": f"{scores['sto_std']:.4f}", "actual_env_steps": steps,
                "train_wall_s": f"{state['train_wall_s']:.1f}", "train_env_steps_per_s": f"{speed:.1f}",
                "eval_wall_s": f"{state['eval_wall_s']:.1f}", "config": identity,
            })
            print(f"{tag} {point} env steps: return {scores['det']:.2f} (deterministic) {scores['sto']:.2f} "
                  f"(stochastic), {speed:.0f} env steps/s", flush=True)
    return f"{tag} finished {points[-1]} env steps"


# ---------------------------------------------------------------------------------------------------- report
def _curves(rows: list[dict[str, str]], column: str) -> dict[str, dict[int, list[float]]]:
    curves: dict[str, dict[int, list[float]]] = {}
    for row in rows:
        curves.setdefault(row["method"], {}).setdefault(int(row["env_steps"]), []).append(float(row[column]))
    return curves


def _ordered(methods: Any) -> list[str]:
    return [m for m in METHODS if m in methods] + sorted(m for m in methods if m not in METHODS)


def _fmt_steps(steps: float) -> str:
    if steps < 1000:
        return str(int(steps))
    return f"{steps / 1000:g}k" if steps < 1_000_000 else f"{steps / 1e6:g}M"


def report_table(rows: list[dict[str, str]], column: str) -> list[str]:
    """Markdown rows: returns at ``REPORT_STEPS``, env steps to reach ``REPORT_RETURNS`` (seed means), speed."""
    curves = _curves(rows, column)
    head = (["method", "seeds", "env steps run"] + [f"return @ {_fmt_steps(s)}" for s in REPORT_STEPS]
            + [f"steps to return {r:g}" for r in REPORT_RETURNS] + ["train s / 100k steps", "train env steps/s"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method in _ordered(curves):
        curve = curves[method]
        seeds = sorted({int(r["seed"]) for r in rows if r["method"] == method})
        if method == "oracle":  # the ceiling: the same value at every budget, it does not learn
            values = curve[0]
            cells = [method, str(len(seeds)), "-", *[f"{np.mean(values):.2f} +- {np.std(values):.2f}"] * len(REPORT_STEPS),
                     *["-"] * (len(REPORT_RETURNS) + 2)]
            lines.append("| " + " | ".join(cells) + " |")
            continue
        top = max(curve)
        cells = [method, str(len(seeds)), _fmt_steps(top)]
        for step in REPORT_STEPS:
            values = curve.get(step)
            cells.append(f"{np.mean(values):.2f} +- {np.std(values):.2f} (n={len(values)})" if values else "not run")
        for target in REPORT_RETURNS:
            hit = [s for s in sorted(curve) if np.mean(curve[s]) >= target]
            cells.append(_fmt_steps(hit[0]) if hit else f"> {_fmt_steps(top)}")
        last = {}
        for row in rows:  # the last evaluation of each seed carries its cumulative training time
            if row["method"] == method and int(row["env_steps"]) >= last.get(int(row["seed"]), (-1, None))[0]:
                last[int(row["seed"])] = (int(row["env_steps"]), row)
        speeds = [int(r["actual_env_steps"]) / float(r["train_wall_s"])
                  for _, r in last.values() if float(r["train_wall_s"]) > 0]
        cells.append(f"{1e5 / np.mean(speeds):.0f}" if speeds else "-")
        cells.append(f"{np.mean(speeds):.0f}" if speeds else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_report(out: Path, table: str = TASK) -> tuple[Path, Path]:
    """Plot and markdown table of ``<out>/<table>.csv`` (each written to a temporary name, then renamed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    csv_path = out / f"{table}.csv"
    rows = read_rows(csv_path)
    if not rows:
        raise FileNotFoundError(f"No results in {csv_path}: run the sweep first (python benchmarks/run.py --methods ...)")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    panels = (("return", "deterministic policy"), ("return_stochastic", "stochastic policy"))
    for ax, (column, title) in zip(axes, panels, strict=True):
        curves = _curves(rows, column)
        for method in _ordered(curves):
            if method == "oracle":
                ax.axhline(float(np.mean(curves[method][0])), color="k", ls="--", lw=1, label="oracle (scripted expert)")
                continue
            steps = np.array(sorted(curves[method]))
            mean = np.array([np.mean(curves[method][s]) for s in steps])
            std = np.array([np.std(curves[method][s]) for s in steps])
            n = len({int(r["seed"]) for r in rows if r["method"] == method})
            ax.plot(steps, mean, label=f"{method} ({n} seed{'s' if n > 1 else ''})")
            ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
        ax.set_title(f"Kitchen MKBL, {title}")
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        ax.legend()
    axes[0].set_ylim(-0.1, 4.1)
    axes[0].set_ylabel("return (subtasks done, max 4): mean +- std over seeds")
    fig.tight_layout()
    png = out / f"{table}.png"
    tmp_png = out / f".{table}.png.tmp"
    fig.savefig(tmp_png, format="png", dpi=110)
    plt.close(fig)
    os.replace(tmp_png, png)

    lines = ["# Kitchen benchmark (microwave, kettle, bottom burner, light switch)", "",
             f"From `{csv_path.name}` ({len(rows)} evaluations). `return`: mean over seeds of each seed's mean "
             "undiscounted return; steps to a return: first evaluation whose seed-mean reaches it ('> N': not "
             "within the N env steps run, a lower bound). Training time excludes evaluations and offline stages.", "",
             "## Deterministic policy", "", *report_table(rows, "return"), "",
             "## Stochastic policy", "", *report_table(rows, "return_stochastic"), "", f"![returns]({table}.png)", ""]
    md = out / f"{table}.md"
    tmp_md = out / f".{table}.md.tmp"
    tmp_md.write_text("\n".join(lines))
    os.replace(tmp_md, md)
    return png, md


# ---------------------------------------------------------------------------------------------------- CLI
def sweep(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    known = (*METHODS, *config["variants"])
    methods = [m for m in args.methods.split(",") if m]
    bad = [m for m in methods if m not in known]
    if bad or not methods:
        raise ValueError(f"--methods takes a comma-separated subset of {known} (the built-in methods and the "
                         f"config's variants), got {args.methods!r}")
    seeds = [int(s) for s in args.seeds.split(",") if s != ""]
    if args.eval_every <= 0 or args.eval_episodes <= 0:
        raise ValueError("--eval-every and --eval-episodes must be positive")
    if not args.table.isidentifier():
        raise ValueError(f"--table names the results files (<table>.csv): use letters, digits and _, got {args.table!r}")
    budgets = parse_budgets(args.env_steps, args.budget, methods, known)
    import torch as th

    th.set_num_threads(1)  # one core per process (the offline stages run here, the runs in --jobs workers)
    out = Path(args.out)
    cache = out / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    if not (cache / ".gitignore").exists():  # datasets, libraries and checkpoints are large: keep them out of git
        (cache / ".gitignore").write_text("# built by benchmarks/run.py\n*\n")
    deadline = time.time() + 60 * args.time_limit_min if args.time_limit_min else 0.0

    # shared artifacts first, once, in this process (flat SAC and the oracle need no data)
    kinds = {m: builtin(config, m) for m in methods}
    uses_data = {m: kinds[m] in SKILL_METHODS or kinds[m] == "bc_sac" for m in methods}
    dataset_path = prepare_dataset(cache, config, args.dataset) if any(uses_data.values()) else Path("")
    libraries: dict[str, str] = {}
    for method in methods:
        base = CLOSED_LOOP.get(kinds[method], kinds[method])
        if base == "extract":
            libraries[method] = str(build_extract_library(cache, dataset_path, config, method))
        elif base == "spirl":
            libraries[method] = str(build_spirl_library(cache, dataset_path, config, method))

    # seed-major order: with two jobs, every method's seed 0 comes before any seed 1
    tasks = [{"method": m, "seed": s, "budget": 0 if m == "oracle" else budgets[m], "eval_every": args.eval_every,
              "eval_episodes": args.eval_episodes, "config": config, "csv": str(out / f"{args.table}.csv"),
              "run_dir": str(cache / "runs" / m / f"seed{s}"), "dataset": str(dataset_path) if uses_data[m] else "",
              "library": libraries.get(m), "deadline": deadline} for s in seeds for m in methods]
    failures = 0
    if args.jobs <= 1:
        for task in tasks:
            print(run_one(task), flush=True)
    else:
        with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(run_one, task): task for task in tasks}
            for future in concurrent.futures.as_completed(futures):
                task = futures[future]
                try:
                    print(future.result(), flush=True)
                except Exception as error:  # report every failed run, keep the others going
                    failures += 1
                    print(f"[{task['method']} seed {task['seed']}] FAILED: {type(error).__name__}: {error}", flush=True)
    if failures:
        print(f"{failures} run(s) failed", file=sys.stderr)
    return 1 if failures else 0


def main(argv: list[str] | None = None) -> int:
    from sb3_extract._notices import quiet_entry_point

    quiet_entry_point()  # gymnasium-robotics' Adroit reward notice, here and in the workers
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        parser = argparse.ArgumentParser(prog="run.py report", description="Plot and table of a finished sweep")
        parser.add_argument("--out", default="benchmarks/results", help="results folder holding <table>.csv")
        parser.add_argument("--table", default=TASK, help="results table name (<table>.csv; e.g. ablations)")
        args = parser.parse_args(argv[1:])
        png, md = write_report(Path(args.out), args.table)
        print(f"wrote {png} and {md}")
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated subset of {','.join(METHODS)}")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    parser.add_argument("--env-steps", type=int, default=300_000, help="env-step budget of every method")
    parser.add_argument("--budget", action="append", default=[], metavar="METHOD=STEPS",
                        help="another budget for one method (repeatable), e.g. --budget sac=100000")
    parser.add_argument("--eval-every", type=int, default=10_000, help="evaluate every this many env steps")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation and policy mode")
    parser.add_argument("--dataset", default=None, help="kitchen Minari dataset folder (default: generate one)")
    parser.add_argument("--out", default="benchmarks/results", help="results folder (CSV, plot, table, cache/)")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML settings of the methods (and variants)")
    parser.add_argument("--table", default=TASK, help="name of the results table: <out>/<table>.csv, .md, .png")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (processes)")
    parser.add_argument("--time-limit-min", type=float, default=0.0,
                        help="do not start a training chunk that would end after this many minutes (0: no limit)")
    return sweep(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
