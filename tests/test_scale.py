"""The scale-out paths of docs/scaling.md, run for real on CPU: DDP pretraining under torchrun and an Optuna RDB study
shared by two zoo processes started at once."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
import yaml
from _offline_data import TINY, make_dataset

from sb3_extract.cli import main
from sb3_extract.library import SkillLibrary

REPO = Path(__file__).resolve().parents[1]


def _child_env() -> dict[str, str]:
    """Environment of child processes: this checkout first on the path, one thread each, headless rendering."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MUJOCO_GL=env.get("MUJOCO_GL", "egl"))
    return env


# ------------------------------------------------------------------------------------------------------- DDP pretraining
GLOBAL_BATCH = 8
STEPS = 40  # 16 segments, 2 global batches per epoch, 20 epochs
#: The DDP run and the one-process run share data, seed, initialisation, window offsets and the global batches (the
#: DistributedSampler interleaves one shuffled order). The skill prior's loss (cross-entropy on s_1) has no noise, so
#: its parameters must agree to float rounding: measured 1e-7 of the update, 0.44 for one unsynchronised rank's half
#: batches. The VAE draws its noise per rank, so the whole model agrees only to SGD noise: measured 0.17 of the update
#: (0.18 for the half-batch run: the noise dominates) and 0.03 of the parameters' norm (another seed: 1.4).
PRIOR_TOLERANCE = 1e-4
MODEL_UPDATE_TOLERANCE = 0.5
MODEL_NORM_TOLERANCE = 0.1
PRETRAIN_FLAGS = [
    "--hidden-dim", str(TINY["hidden_dim"]), "--prior-hidden-dim", str(TINY["prior_hidden_dim"]),
    "--prior-layers", str(TINY["prior_layers"]), "--z-dim", str(TINY["z_dim"]), "--max-len", str(TINY["max_len"]),
    "--epochs", "20", "--val-fraction", "0", "--best-metric", "none", "--no-tensorboard", "--no-progress-bar",
    "--device", "cpu",
]  # fmt: skip


def _difference(a: SkillLibrary, b: SkillLibrary, reference: dict[str, th.Tensor] | None, prefix: str = "") -> float:
    """``||theta_a - theta_b|| / ||theta_a - reference||`` over the parameters named ``prefix*`` (reference None: 0)."""
    sa, sb = a.model.state_dict(), b.model.state_dict()
    keys = [k for k in sa if k.startswith(prefix)]
    assert keys and sa.keys() == sb.keys()
    diff = sum(float(((sa[k].double() - sb[k].double()) ** 2).sum()) for k in keys)
    ref = sum(float(((sa[k].double() - (0.0 if reference is None else reference[k].double())) ** 2).sum()) for k in keys)
    return float(np.sqrt(diff / ref))


def test_ddp_pretraining_matches_one_process_with_the_same_global_batch(tmp_path):
    data = make_dataset(n_traj=8, length=24).to_npz(tmp_path / "demos.npz")
    extract = ["extract", "--dataset", str(data), "--out", str(tmp_path / "skills"), "--cache-dir", "none",
               "--embedder", "action", "--n-skills", "2", "--smoothing-window", "3", "--n-init", "1", "--no-progress-bar"]
    assert main(extract) == 0
    pretrain = ["pretrain", "--extraction", str(tmp_path / "skills"), *PRETRAIN_FLAGS]

    def one_process(name: str, *flags: str) -> SkillLibrary:
        assert main([*pretrain, "--out", str(tmp_path / name), *flags]) == 0
        return SkillLibrary.load(tmp_path / name / "library")

    one = one_process("one", "--batch-size", str(GLOBAL_BATCH))
    init = one_process("init", "--batch-size", str(GLOBAL_BATCH), "--lr", "1e-12")  # a rate too small to move it
    half = one_process("half", "--batch-size", str(GLOBAL_BATCH // 2), "--max-steps", str(STEPS))  # as one rank alone
    # the command of docs/scaling.md on one machine: two CPU processes (gloo); --batch-size is per process
    ddp = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "sb3_extract.cli", *pretrain, "--out", str(tmp_path / "ddp"), "--batch-size", str(GLOBAL_BATCH // 2)]
    done = subprocess.run(ddp, env=_child_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    distributed = SkillLibrary.load(tmp_path / "ddp" / "library")

    assert one.stats["pretrain"]["steps"] == distributed.stats["pretrain"]["steps"] == STEPS
    assert distributed.config == one.config
    theta0 = init.model.state_dict()
    prior, half_prior = (_difference(lib, one, theta0, "skill_prior.") for lib in (distributed, half))
    assert prior < PRIOR_TOLERANCE < half_prior, (prior, half_prior)
    assert _difference(distributed, one, theta0) < MODEL_UPDATE_TOLERANCE
    assert _difference(distributed, one, None) < MODEL_NORM_TOLERANCE
    losses, distributed_losses = one.stats["pretrain"]["final_losses"], distributed.stats["pretrain"]["final_losses"]
    assert distributed_losses.keys() == losses.keys()
    np.testing.assert_allclose(distributed_losses["train/skill_prior"], losses["train/skill_prior"], rtol=1e-4)
    # only rank 0 wrote: the same run folder as one process
    assert sorted(p.name for p in (tmp_path / "ddp").iterdir()) == sorted(p.name for p in (tmp_path / "one").iterdir())


# ------------------------------------------------------------------------------------------- sweeps over machines (RDB)
KITCHEN = "sb3_extract/KitchenMKBL-v0"


def _tiny_kitchen_config(tmp_path: Path) -> Path:
    """The shipped kitchen zoo entry with a tiny random library and small sizes."""
    import gymnasium as gym

    from sb3_extract.testing import make_tiny_library

    env = gym.make(KITCHEN)
    library = make_tiny_library(env.observation_space, env.action_space, n_skills=3, max_len=10, use_progress=False)
    env.close()
    path = library.save(tmp_path / "library")
    from sb3_extract.zoo import CONFIG_DIR  # the packaged defaults

    table = yaml.safe_load((CONFIG_DIR / "prior_sac.yml").read_text())
    entry = table[KITCHEN]
    entry["env_wrapper"][0]["sb3_extract.SkillEnvWrapper"]["library"] = str(path)
    entry.update(learning_starts=10, batch_size=16, buffer_size=1000, policy_kwargs="dict(net_arch=[32, 32])")
    conf = tmp_path / "prior_sac.yml"
    conf.write_text(yaml.safe_dump(table))
    return conf


def test_two_zoo_workers_started_at_once_share_one_optuna_study(tmp_path):
    optuna = pytest.importorskip("optuna")
    pytest.importorskip("rl_zoo3")
    conf = _tiny_kitchen_config(tmp_path)
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    # the command of docs/scaling.md: every worker (here two processes, in practice one per machine) gets the same
    # --storage and --study-name, and its own log folders
    workers = [
        subprocess.Popen(
            [sys.executable, "-m", "sb3_extract.zoo", "optimize", "--env", KITCHEN, "-conf", str(conf),
             "--storage", storage, "--study-name", "s", "--n-trials", "1", "--n-startup-trials", "1",
             "-n", "300", "--n-evaluations", "1", "--eval-episodes", "1", "--no-optim-plots", "--num-threads", "1",
             "-f", str(tmp_path / f"logs{i}"), "--optimization-log-path", str(tmp_path / f"trials{i}")],
            env=_child_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        for i in range(2)
    ]  # fmt: skip
    outputs = [worker.communicate(timeout=300)[0] for worker in workers]
    assert [worker.returncode for worker in workers] == [0, 0], "\n".join(out[-3000:] for out in outputs)

    study = optuna.load_study(study_name="s", storage=storage)
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(trials) == 2 and all(np.isfinite(t.value) for t in trials)
    # each worker evaluated its own trial of the shared study (rl-zoo3 names the folders by the study's trial number)
    per_worker = [{p.name for p in (tmp_path / f"trials{i}").iterdir()} for i in range(2)]
    assert all(len(names) == 1 for names in per_worker)
    assert set.union(*per_worker) == {f"trial_{t.number}" for t in trials}
