"""The rl-zoo3 launcher: prior_sac trains and enjoys through rl-zoo3's own train/enjoy; bad configs fail early."""

import inspect
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import sb3_extract  # noqa: F401  (registers the kitchen env)
from sb3_extract import zoo
from sb3_extract.testing import PointGoalEnv, make_tiny_library

pytest.importorskip("rl_zoo3")

ENV_ID = "sb3_extract/KitchenMKBL-v0"
ENV_NAME = "sb3_extract-KitchenMKBL-v0"  # rl-zoo3's folder name for the id
WRAPPER = "sb3_extract.SkillEnvWrapper"  # the public path the shipped configs use
CONFIGS = zoo.CONFIG_DIR  # the packaged defaults (sb3_extract/zoo_configs/)
REPO_CONFIGS = Path(__file__).resolve().parent.parent / "zoo_configs"  # the editable copy


@pytest.fixture(scope="module")
def kitchen_library(tmp_path_factory) -> Path:
    env = gym.make(ENV_ID)
    # no progress head: every skill runs its full 10 steps, so a 280-step episode is exactly 28 decisions
    library = make_tiny_library(env.observation_space, env.action_space, n_skills=3, max_len=10, use_progress=False)
    env.close()
    return library.save(tmp_path_factory.mktemp("lib") / "library")


def write_config(path: Path, library: str | Path, **overrides) -> Path:
    """The shipped kitchen entry with another library path and small sizes."""
    table = yaml.safe_load((CONFIGS / "prior_sac.yml").read_text())
    entry = table[ENV_ID]
    entry["env_wrapper"][0][WRAPPER]["library"] = str(library)
    entry.update(learning_starts=10, batch_size=16, buffer_size=1000, policy_kwargs="dict(net_arch=[32, 32])")
    entry.update(overrides)
    path.write_text(yaml.safe_dump(table))
    return path


def test_train_and_enjoy(kitchen_library, tmp_path, capsys):
    conf = write_config(tmp_path / "prior_sac.yml", kitchen_library)
    logs = tmp_path / "logs"
    common = ["--env", ENV_ID, "-f", str(logs), "--num-threads", "1"]
    rc = zoo.main(["train", *common, "-conf", str(conf), "-n", "300", "--eval-freq", "150", "--eval-episodes", "1",
                   "--seed", "0"])
    assert rc == 0
    run = logs / "prior_sac" / f"{ENV_NAME}_1"
    assert (run / f"{ENV_NAME}.zip").is_file()
    saved = yaml.load((run / ENV_NAME / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(saved)["env_wrapper"][0][WRAPPER]["library"] == str(kitchen_library)
    # Monitor sits inside SkillEnvWrapper: its episode lengths are environment steps (280), not decisions (28)
    monitor = np.genfromtxt(run / "0.monitor.csv", delimiter=",", skip_header=2, ndmin=2)
    assert monitor[0, 1] == 280
    # --eval-freq counts environment steps for prior_sac: evaluations near 150 and 300, not every 150 decisions
    with np.load(run / "evaluations.npz") as data:
        steps = data["timesteps"]
    assert len(steps) == 2 and 150 <= steps[0] < 160 and steps[1] >= 300
    capsys.readouterr()

    # enjoy rebuilds the SkillEnvWrapper env from the saved config.yml and runs the loaded PriorSAC
    rc = zoo.main(["enjoy", *common, "-n", "60"])  # the kitchen has no window: --no-render is added
    assert rc == 0
    captured = capsys.readouterr()
    assert "running with --no-render" in captured.err
    out = captured.out
    assert "2 Episodes" in out and "Mean episode length: 28.00" in out
    # as rl-zoo3 does for its own off-policy algorithms, enjoy loads the model without a full replay buffer
    from rl_zoo3.utils import ALGOS

    from sb3_extract.algos import PriorSAC

    loaded = ALGOS["prior_sac"].load(run / f"{ENV_NAME}.zip")
    assert isinstance(loaded, PriorSAC) and loaded.replay_buffer.buffer_size == 1
    zoo.register()
    assert ALGOS["prior_sac"] is PriorSAC


def test_missing_library_fails_before_training(tmp_path, capsys):
    missing = tmp_path / "nowhere" / "library"
    conf = write_config(tmp_path / "prior_sac.yml", missing)
    rc = zoo.main(["train", "--env", ENV_ID, "-conf", str(conf), "-n", "100", "-f", str(tmp_path / "logs")])
    assert rc == 2
    err = capsys.readouterr().err
    assert f"skill library {missing} does not exist" in err and "sb3-extract demo" in err and str(conf) in err
    assert not (tmp_path / "logs").exists()  # nothing was started


def test_library_for_another_env(tmp_path, capsys):
    point = PointGoalEnv()
    library = make_tiny_library(point.observation_space, point.action_space).save(tmp_path / "point_library")
    conf = write_config(tmp_path / "prior_sac.yml", library)
    rc = zoo.main(["train", "--env", ENV_ID, "-conf", str(conf), "-n", "100", "-f", str(tmp_path / "logs")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "does not fit sb3_extract/KitchenMKBL-v0" in err and "2-d Box actions" in err
    assert not (tmp_path / "logs").exists()


def test_gamma_mismatch(kitchen_library, tmp_path, capsys):
    # semi-MDP discounting needs the wrapper's gamma (the default per-decision discount does not use it)
    conf = write_config(tmp_path / "prior_sac.yml", kitchen_library, gamma=0.95, smdp=True)
    rc = zoo.main(["train", "--env", ENV_ID, "-conf", str(conf), "-n", "100", "-f", str(tmp_path / "logs")])
    assert rc == 2
    assert "gamma=0.99 but prior_sac has gamma=0.95" in capsys.readouterr().err


def test_normalize_observations_refused(kitchen_library, tmp_path, capsys):
    # rl-zoo3's `normalize: true` is VecNormalize(norm_obs=True): the priors would get normalised observations
    conf = write_config(tmp_path / "prior_sac.yml", kitchen_library, normalize=True)
    rc = zoo.main(["train", "--env", ENV_ID, "-conf", str(conf), "-n", "100", "-f", str(tmp_path / "logs")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "would normalise the observations" in err and "'norm_obs': False" in err and str(conf) in err
    assert not (tmp_path / "logs").exists()
    for normalize in (True, "{'norm_obs': True}", "{'norm_reward': True}", {"norm_obs": True}):
        with pytest.raises(zoo.ZooConfigError, match="fitted on raw"):
            zoo.check_normalize({"normalize": normalize})
    for normalize in (False, "{'norm_obs': False, 'norm_reward': True}", {"norm_obs": False}):
        zoo.check_normalize({"normalize": normalize})  # rewards only: fine
    zoo.check_normalize({"normalize": True}, algo="sac")  # other algorithms: rl-zoo3's business


def test_enjoy_checks_the_saved_config(kitchen_library, tmp_path, capsys):
    # a run whose library has since been removed: enjoy names the saved config instead of failing in a worker
    stats = tmp_path / "logs" / "prior_sac" / f"{ENV_NAME}_1" / ENV_NAME
    stats.mkdir(parents=True)
    (stats.parent / f"{ENV_NAME}.zip").write_bytes(b"")
    entry = {"env_wrapper": [{WRAPPER: {"library": str(tmp_path / "gone")}}], "policy": "SkillPolicy"}
    (stats / "config.yml").write_text(yaml.dump(entry))
    rc = zoo.main(["enjoy", "--env", ENV_ID, "-f", str(tmp_path / "logs"), "--no-render"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "saved config" in err and "does not exist" in err


def test_register_and_sampler():
    optuna = pytest.importorskip("optuna")
    from rl_zoo3 import hyperparams_opt, utils

    from sb3_extract.algos import PriorSAC

    zoo.register()
    assert utils.ALGOS["prior_sac"] is PriorSAC
    assert hyperparams_opt.HYPERPARAMS_SAMPLER["prior_sac"] is zoo.sample_prior_sac_params
    params = {"learning_rate": 1e-4, "batch_size_pow": 6, "tau": 0.01, "train_freq": 3, "alpha_d": 0.2, "alpha_z": 0.05,
              "net_arch": "medium"}
    sampled = zoo.sample_prior_sac_params(optuna.trial.FixedTrial(params), 0, 1, {})
    assert sampled["batch_size"] == 64 and sampled["gradient_steps"] == 3
    assert sampled["policy_kwargs"]["net_arch"] == [256, 256]
    assert "gamma" not in sampled  # fixed by the wrapper entry
    assert set(sampled) <= set(inspect.signature(PriorSAC.__init__).parameters)
    assert hyperparams_opt.HYPERPARAMS_CONVERTER["prior_sac"](params) == sampled


@pytest.mark.parametrize("conf", sorted(CONFIGS.glob("*.yml")), ids=lambda p: p.name)
def test_shipped_configs(conf):
    """Every entry of every shipped config names a registered env and only keys the algorithm or rl-zoo3 takes."""
    from rl_zoo3.utils import ALGOS

    from sb3_extract.wrapper import SkillEnvWrapper

    zoo.register()
    zoo.register_envs()
    algo = "prior_sac" if conf.name.startswith("prior_sac") else conf.stem.split("_")[0]
    table = yaml.safe_load(conf.read_text())
    zoo_keys = {"n_timesteps", "env_wrapper", "n_envs", "normalize", "frame_stack", "env_kwargs", "callback"}
    accepted = set(inspect.signature(ALGOS[algo].__init__).parameters) | zoo_keys
    wrapper_args = set(inspect.signature(SkillEnvWrapper.__init__).parameters)
    for env_id, entry in table.items():
        assert env_id in gym.registry, f"{conf.name}: the launcher does not register {env_id}"
        assert set(entry) <= accepted, f"{conf.name}[{env_id}] has unknown keys {set(entry) - accepted}"
        assert zoo._default_conf(algo, env_id) is not None  # the launcher finds it without -conf
        if algo == "prior_sac":
            kwargs = entry["env_wrapper"][-1][WRAPPER]
            assert set(kwargs) <= wrapper_args and kwargs["gamma"] == entry["gamma"]
            assert str(kwargs["library"]).startswith("runs/")
    if conf.name in ("prior_sac.yml", "sac.yml"):
        assert ENV_ID in table
    if conf.name == "prior_sac.yml":
        assert table[ENV_ID]["env_wrapper"][0][WRAPPER]["library"] == "runs/demo/library"  # what `sb3-extract demo` writes


def test_configs_ship_with_the_package():
    """The defaults live in the package (so a wheel has them); zoo_configs/ of the repository is the same files."""
    assert CONFIGS == Path(sb3_extract.__file__).resolve().parent / "zoo_configs"
    packaged = sorted(path.name for path in CONFIGS.glob("*.yml"))
    assert packaged == ["prior_sac.yml", "prior_sac_libero.yml", "sac.yml"]
    if REPO_CONFIGS.is_dir():  # a clone: the editable copy must not drift from what ships
        assert sorted(path.name for path in REPO_CONFIGS.glob("*.yml")) == packaged
        for name in packaged:
            assert (REPO_CONFIGS / name).read_text() == (CONFIGS / name).read_text(), f"zoo_configs/{name} differs"
    for name in packaged:
        assert "sb3_extract.wrapper" not in (CONFIGS / name).read_text()  # the public path only


def test_train_without_conf_uses_the_packaged_defaults(kitchen_library, tmp_path, monkeypatch, capsys):
    # the packaged prior_sac.yml names runs/demo/library, relative to the folder the command runs in
    monkeypatch.chdir(tmp_path)
    rc = zoo.main(["train", "--env", ENV_ID, "-n", "100", "-f", "logs"])
    assert rc == 2  # no library there yet: the preflight names the packaged file, nothing is trained
    err = capsys.readouterr().err
    assert f"using the default hyperparameters in {CONFIGS / 'prior_sac.yml'}" in err
    assert f"zoo config {CONFIGS / 'prior_sac.yml'}" in err and "runs/demo/library" in err and "does not exist" in err
    assert not (tmp_path / "logs").exists()

    (tmp_path / "runs" / "demo").mkdir(parents=True)
    (tmp_path / "runs" / "demo" / "library").symlink_to(kitchen_library)
    rc = zoo.main(["train", "--env", ENV_ID, "-n", "60", "-f", "logs", "--num-threads", "1", "--seed", "0",
                   "-params", "policy_kwargs:dict(net_arch=[32,32])", "--eval-freq", "-1"])
    assert rc == 0
    saved = dict(yaml.load((tmp_path / "logs" / "prior_sac" / f"{ENV_NAME}_1" / ENV_NAME / "config.yml").read_text(),
                           Loader=yaml.UnsafeLoader))
    default = yaml.safe_load((CONFIGS / "prior_sac.yml").read_text())[ENV_ID]
    assert saved["env_wrapper"] == default["env_wrapper"]  # public wrapper path, runs/demo/library
    for key in ("alpha_d", "alpha_z", "kl_reduction", "buffer_size", "learning_starts"):
        assert saved[key] == default[key], key
    capsys.readouterr()


def test_module_entry_point(tmp_path):
    """`python -m sb3_extract.zoo ...` as users type it: one `error:` line and exit status 2, no traceback."""
    import subprocess
    import sys

    conf = write_config(tmp_path / "prior_sac.yml", tmp_path / "missing")
    result = subprocess.run([sys.executable, "-m", "sb3_extract.zoo", "train", "--env", ENV_ID, "-conf", str(conf)],
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 2
    assert "error:" in result.stderr and "does not exist" in result.stderr and "Traceback" not in result.stderr
    usage = subprocess.run([sys.executable, "-m", "sb3_extract.zoo"], capture_output=True, text=True, timeout=60)
    assert usage.returncode == 2 and "train,enjoy,optimize" in usage.stderr


@pytest.mark.slow  # ~15 s: two short optuna trials
def test_optimize(kitchen_library, tmp_path, capsys):
    """Trials are evaluated (finite value) although rl-zoo3 computes their evaluation interval in env steps."""
    pandas = pytest.importorskip("pandas")  # rl-zoo3 writes the study report with pandas
    conf = write_config(tmp_path / "prior_sac.yml", kitchen_library)
    rc = zoo.main(["optimize", "--env", ENV_ID, "-conf", str(conf), "-n", "300", "--n-evaluations", "1", "--n-trials", "2",
                   "--n-startup-trials", "1", "--eval-episodes", "1", "-f", str(tmp_path / "logs"), "--no-optim-plots",
                   "--seed", "1", "--num-threads", "1"])
    assert rc == 0
    (report,) = (tmp_path / "logs" / "prior_sac").glob("report_*.csv")
    values = pandas.read_csv(report)["value"].to_numpy()
    assert len(values) == 2 and np.isfinite(values).all()  # counted in decisions, no trial would be evaluated (-inf)
