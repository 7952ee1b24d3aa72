"""The main job: the whole EXTRACT method on the embedded default world (scripted Franka Kitchen).

``sb3-extract demo [--out DIR]`` runs five cached stages, each in its own folder of ``DIR``:

1. ``data/``: a scripted kitchen dataset (Minari format; subtask orders exclude the target order);
2. ``extract/``: embeddings (cached), K-means skills, smoothed labels, segments;
3. ``pretrain/`` and ``library/``: the skill VAE and priors, saved as a :class:`~sb3_extract.SkillLibrary`;
4. ``rl/``: ``PriorSAC`` trained on the target task (microwave, kettle, bottom burner, light switch), with
   checkpoints so that an interrupted run resumes;
5. ``summary.json``: return of the untrained prior policy and of the trained policy, skills found, wall time.

A second run reuses every finished stage; a finished library is only replaced with ``force=True``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_OUT = "runs/demo"


@dataclass(frozen=True)
class DemoConfig:
    """Sizes of the demo's stages (defaults: about 10 minutes on a 2-core CPU; ``FULL_DEMO``: the paper's sizes)."""

    episodes: int = 200
    """Scripted episodes to generate (kitchen-mixed has 621)."""
    n_skills: int = 8
    """K, the number of skills (K-means clusters)."""
    embedder: str = "state"
    """Embedder of the extraction stage ('state' needs no weights; 'r3m' needs a checkpoint and rendered frames)."""
    pretrain_steps: int = 800
    """Gradient steps of skill-model pretraining (batches of 128 windows)."""
    rl_env_steps: int = 50_000
    """Environment steps of PriorSAC training."""
    n_envs: int = 1
    """Parallel training envs (SubprocVecEnv when > 1)."""
    gradient_steps: int = 2
    """PriorSAC gradient steps per skill decision (updates are cheap next to a 20-step skill)."""
    learning_starts: int = 2_000
    """Environment steps of prior-policy warm-up before the first update."""
    eval_episodes: int = 10
    """Episodes of each evaluation (before and after training)."""
    seed: int = 0
    """Seed of every stage."""
    workers: int = 2
    """Processes for dataset generation."""


FULL_DEMO = DemoConfig(episodes=600, pretrain_steps=50_000, rl_env_steps=3_000_000, n_envs=2, gradient_steps=1,
                       learning_starts=10_000, eval_episodes=20)


def _console() -> Any:
    from rich.console import Console

    return Console()


def _stage(console: Any, index: int, title: str) -> None:
    console.rule(f"[bold]{index}/5 {title}")


def dataset_stage(out: Path, config: DemoConfig, console: Any) -> Path:
    """Generate the scripted kitchen dataset into ``out/data`` unless a valid one is there."""
    from sb3_extract.envs import kitchen_data

    path = out / "data"
    if path.exists():
        kitchen_data.load_kitchen_dataset(path)  # raises a clear error if it is not a kitchen dataset
        console.print(f"reusing dataset {path}")
        return path
    kitchen_data.generate_kitchen_dataset(path, episodes=config.episodes, seed=config.seed, workers=config.workers,
                                          progress=True)
    return path


def extract_stage(out: Path, dataset: Any, config: DemoConfig, console: Any) -> Any:
    """Embed, cluster and segment the dataset into ``out/extract`` (reused when present)."""
    from sb3_extract.offline.cluster import ClusterConfig
    from sb3_extract.offline.extract import ExtractOptions, extract_to_folder
    from sb3_extract.offline.extraction_io import load_extraction

    folder = out / "extract"
    if (folder / "extraction.json").exists():
        console.print(f"reusing extraction {folder}")
        return load_extraction(folder)[0]
    options = ExtractOptions(out=str(folder), dataset=str((out / "data").resolve()), embedder=config.embedder,
                             cache_dir=str(out / "cache"))
    result, _ = extract_to_folder(options, ClusterConfig(n_skills=config.n_skills, seed=config.seed), dataset=dataset,
                                  spec=options.dataset)
    return result


def pretrain_stage(out: Path, dataset: Any, extraction: Any, config: DemoConfig, force: bool, console: Any) -> Any:
    """Pretrain the skill model (resuming an interrupted run) and save the library to ``out/library``."""
    from sb3_extract.library import SkillLibrary
    from sb3_extract.offline.pretrain import PretrainConfig, pretrain_library

    final = out / "library"
    if final.exists() and not force:
        console.print(f"reusing library {final} (pass --force to retrain it)")
        return SkillLibrary.load(final, device="cpu")
    run_dir = out / "pretrain"
    resume = run_dir.exists() and any((run_dir / "checkpoints").glob("*.pt")) and not force
    # a step budget (the demo's few hundred segments make an epoch only a couple of batches)
    pretrain_config = PretrainConfig(epochs=1_000_000, max_steps=config.pretrain_steps, checkpoint_interval=50,
                                     seed=config.seed)
    library = pretrain_library(dataset, extraction, pretrain_config, out_dir=run_dir, resume=resume,
                               embedder={"name": config.embedder}, action_low=-np.ones(9), action_high=np.ones(9))
    library.save(final)
    return library


def _make_env(library_path: str, gamma: float, monitor_dir: str | None, n_envs: int, seed: int) -> Any:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import sb3_extract  # noqa: F401  (registers the kitchen env)
    from sb3_extract.wrapper import SkillEnvWrapper

    return make_vec_env(
        sb3_extract.KITCHEN_TARGET_ENV_ID,
        n_envs=n_envs,
        seed=seed,
        monitor_dir=monitor_dir,
        wrapper_class=SkillEnvWrapper,  # type: ignore[arg-type]
        wrapper_kwargs={"library": library_path, "gamma": gamma},
        vec_env_cls=SubprocVecEnv if n_envs > 1 else DummyVecEnv,
    )


def rl_stage(out: Path, library: Any, config: DemoConfig, console: Any) -> dict[str, Any]:
    """Train PriorSAC on the target task in ``out/rl`` (resuming from its last checkpoint) and evaluate it."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    from sb3_extract.algos import PriorSAC
    from sb3_extract.evaluation import evaluate_returns

    folder = out / "rl"
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / "prior_sac.zip"
    library_path = str(out / "library")
    gamma = 0.99
    eval_env = _make_env(library_path, gamma, None, 1, config.seed + 1000)

    if final.exists():
        console.print(f"reusing trained model {final}")
        model = PriorSAC.load(final, env=eval_env, device="cpu")
        summary = json.loads((folder / "evaluation.json").read_text()) if (folder / "evaluation.json").exists() else {}
        summary["after"] = summary.get("after") or evaluate_returns(model, eval_env, config.eval_episodes)
        return summary

    train_env = _make_env(library_path, gamma, str(folder / "monitor"), config.n_envs, config.seed)
    checkpoints = sorted((folder / "checkpoints").glob("prior_sac_*_steps.zip"), key=lambda p: int(p.stem.split("_")[-2]))
    before = None
    if checkpoints:
        console.print(f"resuming from {checkpoints[-1]}")
        model = PriorSAC.load(checkpoints[-1], env=train_env, device="cpu")
        buffer = checkpoints[-1].with_name(checkpoints[-1].stem.replace("prior_sac", "prior_sac_replay_buffer") + ".pkl")
        if buffer.exists():
            model.load_replay_buffer(buffer)
        previous = folder / "evaluation.json"
        before = json.loads(previous.read_text()).get("before") if previous.exists() else None
    else:
        model = PriorSAC("SkillPolicy", train_env, gamma=gamma, seed=config.seed, device="cpu",
                         gradient_steps=config.gradient_steps, learning_starts=config.learning_starts,
                         tensorboard_log=str(folder / "tensorboard"), verbose=0)
    if before is None:
        console.print("evaluating the untrained prior policy")
        before = evaluate_returns(model, eval_env, config.eval_episodes)
        (folder / "evaluation.json").write_text(json.dumps({"before": before}, indent=2))
    remaining = config.rl_env_steps - model.num_timesteps
    # a checkpoint about every 10% of training (in decisions: callbacks are called once per decision)
    save_freq = max(config.rl_env_steps // (10 * 20 * config.n_envs), 50)
    callback = CheckpointCallback(save_freq, str(folder / "checkpoints"), name_prefix="prior_sac", save_replay_buffer=True)
    if remaining > 0:
        model.learn(remaining, callback=callback, progress_bar=True, reset_num_timesteps=not checkpoints,
                    tb_log_name="PriorSAC")
    model.save(folder / "prior_sac.tmp.zip")
    os.replace(folder / "prior_sac.tmp.zip", final)
    after = evaluate_returns(model, eval_env, config.eval_episodes)
    summary = {"before": before, "after": after, "env_steps": int(model.num_timesteps)}
    (folder / "evaluation.json").write_text(json.dumps(summary, indent=2))
    train_env.close()
    return summary


def run_demo(out: str | os.PathLike = DEFAULT_OUT, config: DemoConfig | None = None, force: bool = False) -> dict[str, Any]:
    """Run (or finish) the demo in ``out`` and return its summary (also written to ``out/summary.json``)."""
    import torch as th

    from sb3_extract.offline.datasets import load_minari

    config = config or DemoConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("MUJOCO_GL", "egl")
    # one torch thread: the updates overlap with the simulator (PriorSAC's overlap_updates) and LSTM training
    # measured slower with 2 threads on a 2-core machine
    th.set_num_threads(1)
    console = _console()
    timings: dict[str, float] = {}

    start = time.perf_counter()
    _stage(console, 1, "scripted kitchen dataset")
    data_path = dataset_stage(out, config, console)
    dataset = load_minari(data_path)
    timings["dataset_s"] = time.perf_counter() - start

    _stage(console, 2, f"skill extraction ({config.embedder} embeddings, K={config.n_skills})")
    t0 = time.perf_counter()
    extraction = extract_stage(out, dataset, config, console)
    timings["extract_s"] = time.perf_counter() - t0

    _stage(console, 3, "skill model and priors")
    t0 = time.perf_counter()
    library = pretrain_stage(out, dataset, extraction, config, force, console)
    timings["pretrain_s"] = time.perf_counter() - t0

    _stage(console, 4, f"PriorSAC on the kitchen target task ({config.rl_env_steps} env steps)")
    t0 = time.perf_counter()
    if force and (out / "rl").exists():
        import shutil

        shutil.rmtree(out / "rl")
    rl = rl_stage(out, library, config, console)
    timings["rl_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - start

    lengths = np.array([s.end - s.start for s in extraction.segments])
    skills = np.array([s.skill for s in extraction.segments])
    summary = {
        "config": dataclasses.asdict(config),
        "dataset": {"path": str(data_path), "episodes": len(dataset), "steps": int(sum(len(t) for t in dataset))},
        "skills": {str(k): _skill_summary(lengths[skills == k]) for k in range(config.n_skills)},
        "return_before": rl["before"],
        "return_after": rl["after"],
        "env_steps": rl.get("env_steps", config.rl_env_steps),
        "timings": timings,
        "paths": {"library": str(out / "library"), "model": str(out / "rl" / "prior_sac.zip"),
                  "tensorboard": str(out / "rl" / "tensorboard"), "monitor": str(out / "rl" / "monitor")},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _print_summary(console, summary)
    return summary


def _skill_summary(lengths: np.ndarray) -> dict[str, Any]:
    return {"segments": int(len(lengths)), "mean_length": float(lengths.mean()) if len(lengths) else 0.0}


def _print_summary(console: Any, summary: dict[str, Any]) -> None:
    from rich.table import Table

    _stage(console, 5, "summary")
    table = Table(title="skills found")
    table.add_column("skill")
    table.add_column("segments", justify="right")
    table.add_column("mean length", justify="right")
    for skill, row in summary["skills"].items():
        table.add_row(skill, str(row["segments"]), f"{row['mean_length']:.1f}")
    console.print(table)
    before, after = summary["return_before"], summary["return_after"]
    console.print(f"return of the untrained prior policy: {before['mean']:.2f} +- {before['std']:.2f} (max 4)")
    console.print(f"return after {summary['env_steps']} env steps:     {after['mean']:.2f} +- {after['std']:.2f}")
    console.print(f"wall time: {summary['timings']['total_s'] / 60:.1f} min")
    for name, path in summary["paths"].items():
        console.print(f"{name:12s} {path}")
