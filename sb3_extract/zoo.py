"""rl-zoo3 launcher: ``python -m sb3_extract.zoo train|enjoy|optimize <rl-zoo3's own arguments>``.

rl-zoo3 has no plugin entry point: its ``--algo`` choices are read from ``rl_zoo3.utils.ALGOS`` when its parser is
built, and tuning looks up ``HYPERPARAMS_SAMPLER[algo]`` (``HYPERPARAMS_CONVERTER[algo]`` to reload a trial).
This module adds ``prior_sac`` to those three dicts, then hands the command line to rl-zoo3's own ``train`` /
``enjoy`` unchanged. ``optimize`` is ``train --optimize-hyperparameters``.

What it adds on top:

* ``--algo`` defaults to ``prior_sac``, and ``-conf`` to the first of ``<algo>.yml`` and ``<algo>_*.yml`` with an
  entry for ``--env`` among the default hyperparameters that ship inside the package (:data:`CONFIG_DIR`,
  ``sb3_extract/zoo_configs/``; rl-zoo3's own files know nothing of our envs). ``zoo_configs/`` of the repository
  holds the same files to copy, edit and pass with ``-conf``;
* before anything is trained or loaded, the ``SkillEnvWrapper`` entries of ``env_wrapper`` are checked: the skill
  library must exist, load, and fit the env (action space, observation spec), and its ``gamma`` must equal the
  algorithm's under semi-MDP discounting; ``normalize`` must leave the observations raw (the priors were fitted on
  them). A bad entry ends the command with one ``error:`` line (exit status 2) naming the config, the entry and
  what to do, instead of a traceback from inside a vectorised env.

rl-zoo3 builds each env as ``wrapper(Monitor(gym.make(env_id)))`` (``make_vec_env`` puts ``Monitor`` inside
``wrapper_class``), so ``Monitor`` sees the low-level steps and the logged episode lengths and returns are in
environment steps. ``enjoy`` rebuilds the same wrapped env from the run's saved ``config.yml`` (its ``-n`` counts
skill decisions) and adds ``--no-render`` for envs without a ``human`` render mode, such as the kitchen.

Examples::

    python -m sb3_extract.zoo train --env sb3_extract/KitchenMKBL-v0 -n 100000 -f logs
    python -m sb3_extract.zoo enjoy --env sb3_extract/KitchenMKBL-v0 -f logs --no-render -n 200
    python -m sb3_extract.zoo optimize --env sb3_extract/KitchenMKBL-v0 -n 50000 --n-trials 20 --storage study.log
    # one study over several machines: the same command on each, against one database (docs/scaling.md)
    python -m sb3_extract.zoo optimize --env sb3_extract/KitchenMKBL-v0 -n 50000 --n-trials 10 \\
        --storage postgresql://user:password@db-host/optuna --study-name kitchen
    python -m sb3_extract.zoo train --algo sac --env sb3_extract/KitchenMKBL-v0   # the flat SAC baseline
"""

from __future__ import annotations

import argparse
import ast
import importlib
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from sb3_extract._notices import quiet_entry_point

ALGO = "prior_sac"
COMMANDS = ("train", "enjoy", "optimize")
#: the default hyperparameters, shipped as package data (``sb3_extract/zoo_configs/*.yml``, in the wheel too)
CONFIG_DIR = Path(__file__).resolve().parent / "zoo_configs"
#: hidden sizes of the critics for the sampler's ``net_arch`` choice
NET_ARCHS: dict[str, list[int]] = {"small": [64, 64], "medium": [256, 256], "big": [400, 300]}

__all__ = [
    "ALGO",
    "ZooConfigError",
    "check_env_wrappers",
    "check_normalize",
    "convert_prior_sac_params",
    "init_study_storage",
    "main",
    "read_zoo_hyperparams",
    "register",
    "register_envs",
    "sample_prior_sac_params",
]


class ZooConfigError(ValueError):
    """A zoo config that cannot work (reported before training starts)."""


# --------------------------------------------------------------------------------------------------------------
# registration and the hyperparameter sampler
# --------------------------------------------------------------------------------------------------------------


def sample_prior_sac_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict[str, Any]) -> dict[str, Any]:
    """Optuna sampler for :class:`~sb3_extract.algos.PriorSAC` (rl-zoo3's ``HYPERPARAMS_SAMPLER`` signature).

    Samples the optimiser (``learning_rate``, ``batch_size``, ``tau``, updates per decision), the critics' width and
    the two KL weights ``alpha_d`` (toward the skill prior) and ``alpha_z`` (toward the argument prior). ``gamma`` is
    *not* sampled: under semi-MDP discounting it must equal the ``gamma`` of the ``SkillEnvWrapper`` entry, which the
    sampler cannot change.

    :param trial: the optuna trial
    :param n_actions: unused (rl-zoo3 passes the Box action size)
    :param n_envs: unused
    :param additional_args: unused (HER options in rl-zoo3)
    :return: PriorSAC keyword arguments
    """
    trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True)
    trial.suggest_int("batch_size_pow", 5, 9)  # 32 .. 512
    trial.suggest_float("tau", 1e-3, 0.08, log=True)
    trial.suggest_int("train_freq", 1, 4)
    trial.suggest_float("alpha_d", 1e-3, 1.0, log=True)
    trial.suggest_float("alpha_z", 1e-3, 1.0, log=True)
    trial.suggest_categorical("net_arch", list(NET_ARCHS))
    return convert_prior_sac_params(dict(trial.params))


def convert_prior_sac_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Sampled values -> PriorSAC keyword arguments (rl-zoo3's ``HYPERPARAMS_CONVERTER`` signature).

    ``batch_size = 2 ** batch_size_pow``; ``gradient_steps = train_freq`` (one update per decision collected);
    ``net_arch`` names the critics' hidden sizes (:data:`NET_ARCHS`).
    """
    hyperparams = dict(sampled_params)
    if "batch_size_pow" in hyperparams:
        hyperparams["batch_size"] = 2 ** int(hyperparams.pop("batch_size_pow"))
    if "train_freq" in hyperparams:
        hyperparams["gradient_steps"] = int(hyperparams["train_freq"])
    if "net_arch" in hyperparams:
        name = hyperparams.pop("net_arch")
        if name not in NET_ARCHS:
            raise ValueError(f"Unknown net_arch {name!r}; choose one of {sorted(NET_ARCHS)}")
        hyperparams["policy_kwargs"] = {**hyperparams.get("policy_kwargs", {}), "net_arch": list(NET_ARCHS[name])}
    return hyperparams


def register(for_enjoy: bool = False) -> None:
    """Add ``prior_sac`` to rl-zoo3's ``ALGOS``, ``HYPERPARAMS_SAMPLER`` and ``HYPERPARAMS_CONVERTER`` (idempotent).

    :param for_enjoy: register a ``PriorSAC`` whose ``load`` builds a one-transition replay buffer, as rl-zoo3's
        ``enjoy`` does for its own off-policy algorithms (a replay buffer of image observations can take gigabytes)
    """
    from rl_zoo3 import hyperparams_opt, utils

    from sb3_extract.algos import PriorSAC

    utils.ALGOS[ALGO] = _prior_sac_for_enjoy() if for_enjoy else PriorSAC
    hyperparams_opt.HYPERPARAMS_SAMPLER[ALGO] = sample_prior_sac_params
    hyperparams_opt.HYPERPARAMS_CONVERTER[ALGO] = convert_prior_sac_params


def _prior_sac_for_enjoy() -> type:
    from sb3_extract.algos import PriorSAC

    class PriorSACForEnjoy(PriorSAC):
        """Loads a plain ``PriorSAC`` with a one-transition replay buffer (enjoy only predicts)."""

        @classmethod
        def load(cls, path: Any, env: Any = None, device: Any = "auto", custom_objects: Any = None,
                 print_system_info: bool = False, force_reset: bool = True, **kwargs: Any) -> Any:
            kwargs.setdefault("buffer_size", 1)
            return PriorSAC.load(path, env=env, device=device, custom_objects=custom_objects,
                                 print_system_info=print_system_info, force_reset=force_reset, **kwargs)

    return PriorSACForEnjoy


class _EnvStepSchedule:
    """Mixin for rl-zoo3's evaluation callbacks: evaluate every ``eval_freq * n_envs`` ENVIRONMENT steps.

    rl-zoo3 derives ``eval_freq`` from step counts (``--eval-freq``, or ``n_timesteps // n_evaluations`` when tuning)
    and divides it by ``n_envs``, assuming one callback call per env step. PriorSAC calls callbacks once per skill
    decision, so counted in calls an evaluation would come a skill length too late, or never within a short trial.
    """

    eval_freq: int
    n_calls: int
    num_timesteps: int
    model: Any

    def _init_callback(self) -> None:
        super()._init_callback()  # type: ignore[misc]
        self._period = int(self.eval_freq) * int(self.model.n_envs)
        self._next_eval = self._period

    def _on_step(self) -> bool:
        if self.eval_freq <= 0 or self.num_timesteps < self._next_eval:
            return True
        while self._next_eval <= self.num_timesteps:
            self._next_eval += self._period
        calls, self.n_calls = self.n_calls, 0  # the parent evaluates when n_calls % eval_freq == 0
        try:
            return super()._on_step()  # type: ignore[misc]
        finally:
            self.n_calls = calls


def _use_env_step_evaluations() -> None:
    """Make rl-zoo3's experiment manager build evaluation callbacks that count environment steps."""
    from rl_zoo3 import callbacks, exp_manager
    from stable_baselines3.common.callbacks import EvalCallback

    # exp_manager looks these names up in its own module namespace when it builds the callbacks
    if not issubclass(exp_manager.EvalCallback, _EnvStepSchedule):
        eval_callback = type("EnvStepEvalCallback", (_EnvStepSchedule, EvalCallback), {})
        exp_manager.EvalCallback = eval_callback  # type: ignore[misc,assignment]
    if not issubclass(exp_manager.TrialEvalCallback, _EnvStepSchedule):
        trial_callback = type("EnvStepTrialEvalCallback", (_EnvStepSchedule, callbacks.TrialEvalCallback), {})
        exp_manager.TrialEvalCallback = trial_callback  # type: ignore[misc,assignment]


# --------------------------------------------------------------------------------------------------------------
# the check before training
# --------------------------------------------------------------------------------------------------------------


def read_zoo_hyperparams(conf: str | os.PathLike, env_id: str) -> dict[str, Any]:
    """The entry for ``env_id`` of a zoo config, looked up as rl-zoo3 does (the env id, else ``default``).

    :param conf: a ``.yml``/``.yaml`` file, a ``.py`` file or an importable module exposing ``hyperparams``
    :param env_id: the Gymnasium id
    :raises ZooConfigError: when the file is missing, unreadable or has no entry for ``env_id``
    """
    conf = str(conf)
    if conf.endswith((".yml", ".yaml")):
        if not Path(conf).is_file():
            raise ZooConfigError(f"Zoo config {conf} does not exist")
        try:
            table = yaml.safe_load(Path(conf).read_text()) or {}
        except yaml.YAMLError as error:
            raise ZooConfigError(f"Zoo config {conf} is not valid YAML: {error}") from error
    elif conf.endswith(".py"):
        if not Path(conf).is_file():
            raise ZooConfigError(f"Zoo config {conf} does not exist")
        namespace: dict[str, Any] = {}
        exec(Path(conf).read_text(), namespace)  # what rl-zoo3 itself does with a .py config
        table = namespace.get("hyperparams", {})
    else:
        try:
            table = importlib.import_module(conf).hyperparams
        except (ImportError, AttributeError) as error:
            raise ZooConfigError(f"Zoo config module {conf} cannot be imported or has no `hyperparams`: {error}") from error
    if not isinstance(table, dict):
        raise ZooConfigError(f"Zoo config {conf} must map env ids to hyperparameters, got {type(table).__name__}")
    if env_id in table:
        return dict(table[env_id])
    if "default" in table:
        return dict(table["default"])
    raise ZooConfigError(f"Zoo config {conf} has no entry for {env_id} (entries: {sorted(table)})")


def _wrapper_entries(hyperparams: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    entries = hyperparams.get("env_wrapper")
    if entries is None:
        return []
    out = []
    for entry in entries if isinstance(entries, list) else [entries]:
        if isinstance(entry, dict):
            if len(entry) != 1:
                raise ZooConfigError(f"env_wrapper entry {entry} must have exactly one key (check the indentation)")
            name, kwargs = next(iter(entry.items()))
            out.append((str(name), dict(kwargs or {})))
        else:
            out.append((entry if isinstance(entry, str) else f"{entry.__module__}.{entry.__qualname__}", {}))
    return out


def _import(name: str) -> Any:
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as error:
        raise ZooConfigError(f"env_wrapper {name} cannot be imported: {error}") from error


def check_env_wrappers(
    env_id: str,
    hyperparams: dict[str, Any],
    env_kwargs: dict[str, Any] | None = None,
    algo: str = ALGO,
    source: str = "the zoo config",
) -> list[Any]:
    """Check the ``SkillEnvWrapper`` entries of ``env_wrapper`` by building the wrapped env once.

    :param env_id: the Gymnasium id
    :param hyperparams: the config entry (``env_wrapper``, ``gamma``, ``smdp``)
    :param env_kwargs: keyword arguments of ``gym.make``
    :param algo: the rl-zoo3 algorithm name (``prior_sac`` needs a ``SkillEnvWrapper``)
    :param source: where the entry came from, for the messages
    :return: the skill libraries the entries name
    :raises ZooConfigError: a missing or unreadable library, one that does not fit the env, a ``gamma`` that differs
        from the algorithm's, or ``prior_sac`` without a ``SkillEnvWrapper``
    """
    import gymnasium as gym

    from sb3_extract.library import SkillLibrary
    from sb3_extract.wrapper import SkillEnvWrapper

    where = f"{source}, entry {env_id!r}"
    entries = _wrapper_entries(hyperparams)
    classes = [_import(name) for name, _ in entries]
    skill_entries = [i for i, cls in enumerate(classes) if isinstance(cls, type) and issubclass(cls, SkillEnvWrapper)]
    example = "env_wrapper:\n  - sb3_extract.SkillEnvWrapper:\n      library: runs/demo/library"
    if algo == ALGO and not skill_entries:
        raise ZooConfigError(f"{where}: prior_sac needs the env wrapped by SkillEnvWrapper; add\n{example}")
    libraries = []
    for i in skill_entries:
        name, kwargs = entries[i]
        path = kwargs.get("library")
        if path is None:
            raise ZooConfigError(f"{where}: the {name} entry has no `library:` path; e.g.\n{example}")
        shown = f"{path}" + ("" if Path(str(path)).is_absolute() else f" (relative to {Path.cwd()})")
        try:
            libraries.append(SkillLibrary.load(path, device="cpu"))
        except FileNotFoundError as error:
            raise ZooConfigError(
                f"{where}: the skill library {shown} does not exist. Create it with `sb3-extract demo` (which writes "
                "runs/demo/library) or `sb3-extract pretrain`, or point `library:` at an existing one."
            ) from error
        except ValueError as error:
            raise ZooConfigError(f"{where}: the skill library {shown} cannot be loaded: {error}") from error
        if algo == ALGO and hyperparams.get("smdp", False):
            wrapper_gamma = float(kwargs.get("gamma", 0.99))
            algo_gamma = float(hyperparams.get("gamma", 0.99))
            if abs(wrapper_gamma - algo_gamma) > 1e-12:
                raise ZooConfigError(
                    f"{where}: SkillEnvWrapper has gamma={wrapper_gamma} but prior_sac has gamma={algo_gamma}; under "
                    "semi-MDP discounting they must agree: set the same `gamma:` in both (or `smdp: false`)"
                )
    if not skill_entries:
        return libraries
    # build the env once, wrapped as rl-zoo3 will, so a library made for another env fails here, not in a worker
    try:
        env = gym.make(env_id, **(env_kwargs or {}))
    except gym.error.Error as error:
        raise ZooConfigError(f"{where}: cannot make {env_id}: {error}") from error
    try:
        for i, ((name, kwargs), cls) in enumerate(zip(entries, classes, strict=True)):
            try:
                env = cls(env, **kwargs)
            except (ValueError, FileNotFoundError) as error:
                if i not in skill_entries:
                    raise ZooConfigError(f"{where}: env_wrapper {name} failed: {error}") from error
                library = libraries[skill_entries.index(i)]
                made_for = f" (it was made from data of {library.env_id})" if library.env_id else ""
                raise ZooConfigError(
                    f"{where}: the skill library {kwargs['library']}{made_for} does not fit {env_id}: {error} "
                    "Point `library:` at a library pretrained for this env."
                ) from error
    finally:
        env.close()
    return libraries


# --------------------------------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------------------------------


def check_normalize(hyperparams: dict[str, Any], algo: str = ALGO, source: str = "the zoo config") -> None:
    """Refuse an rl-zoo3 ``normalize`` entry that would normalise prior_sac's observations (VecNormalize's default).

    The skill library's priors were fitted on raw observations (see
    :func:`~sb3_extract.algos.prior_sac.prior_sac.refuse_normalized_observations`); ``normalize:
    "{'norm_obs': False, 'norm_reward': True}"`` is fine. An entry that is not a literal (rl-zoo3 ``eval``-s the
    string) is left to PriorSAC's own check.

    :raises ZooConfigError: for ``normalize: true`` or ``norm_obs`` not set to false
    """
    normalize = hyperparams.get("normalize", False)
    if algo != ALGO or not normalize:
        return
    if isinstance(normalize, str):
        try:
            normalize = ast.literal_eval(normalize)
        except (ValueError, SyntaxError):
            return
    norm_obs = normalize.get("norm_obs", True) if isinstance(normalize, dict) else bool(normalize)
    if norm_obs:
        raise ZooConfigError(
            f"{source}: `normalize: {hyperparams['normalize']}` would normalise the observations, but the skill "
            "library's priors (which prior_sac's policy starts from and is regularised toward) were fitted on raw "
            "observations. Remove `normalize`, or normalise rewards only: normalize: \"{'norm_obs': False, "
            "'norm_reward': True}\""
        )


def _store_dict(values: list[str]) -> dict[str, Any]:
    # rl-zoo3's StoreDict: key:python-expression
    from rl_zoo3.utils import StoreDict

    namespace = argparse.Namespace()
    StoreDict(["--x"], "x")(None, namespace, values)  # type: ignore[arg-type]
    return namespace.x


def _known_args(rest: list[str], command: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default=None)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("-params", "--hyperparams", nargs="+", default=None)
    parser.add_argument("--env-kwargs", nargs="+", default=None)
    parser.add_argument("--gym-packages", nargs="+", default=[])
    parser.add_argument("-f", "--folder", "--log-folder", dest="folder",
                        default="rl-trained-agents" if command == "enjoy" else "logs")
    parser.add_argument("--exp-id", type=int, default=0)
    parser.add_argument("--load-best", action="store_true")
    parser.add_argument("--load-checkpoint", type=int, default=None)
    parser.add_argument("--load-last-checkpoint", action="store_true")
    parser.add_argument("--storage", default=None)
    known, _ = parser.parse_known_args(rest)
    return known


def init_study_storage(storage: str, attempts: int = 8) -> None:
    """Create the tables of an Optuna RDB storage (``sqlite:///...``, ``postgresql://...``, ``mysql://...``) if they
    are missing, retrying while another worker does the same.

    Optuna's schema set-up is not atomic: workers started at once on a fresh database race on it, and all but one fail
    (``UNIQUE constraint failed: alembic_version.version_num`` on SQLite). Once the tables exist, rl-zoo3's
    ``create_study(load_if_exists=True)`` lets every worker join the one study. Journal files (``*.log``) need nothing.

    :param storage: the ``--storage`` URL
    :param attempts: tries before the last error is raised
    """
    import random
    import time

    import optuna
    from sqlalchemy.exc import SQLAlchemyError

    for attempt in range(attempts):
        try:
            optuna.storages.RDBStorage(storage)
            return
        except (SQLAlchemyError, optuna.exceptions.StorageInternalError):
            if attempt == attempts - 1:
                raise
            time.sleep(random.uniform(0.1, 0.5) * (attempt + 1))


def _default_conf(algo: str, env_id: str) -> str | None:
    """The packaged ``<algo>.yml``, else the first packaged ``<algo>_*.yml``, that has an entry for ``env_id``."""
    candidates = [CONFIG_DIR / f"{algo}.yml", *sorted(CONFIG_DIR.glob(f"{algo}_*.yml"))]
    for conf in candidates:
        if conf.is_file():
            table = yaml.safe_load(conf.read_text()) or {}
            if env_id in table:
                return str(conf)
    return None


def _preflight_train(known: argparse.Namespace, algo: str) -> None:
    hyperparams = read_zoo_hyperparams(known.conf_file, known.env)
    if known.hyperparams:
        hyperparams.update(_store_dict(known.hyperparams))
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    if known.env_kwargs:
        env_kwargs = _store_dict(known.env_kwargs)  # rl-zoo3: the command line replaces the config's
    check_normalize(hyperparams, algo, source=f"zoo config {known.conf_file}, entry {known.env!r}")
    check_env_wrappers(known.env, hyperparams, env_kwargs, algo, source=f"zoo config {known.conf_file}")


def _preflight_enjoy(known: argparse.Namespace, algo: str) -> None:
    from huggingface_sb3 import EnvironmentName
    from rl_zoo3.utils import get_model_path, get_saved_hyperparams

    env_name = EnvironmentName(known.env)
    try:
        _, _, log_path = get_model_path(known.exp_id, known.folder, algo, env_name, known.load_best,
                                        known.load_checkpoint, known.load_last_checkpoint)
    except (AssertionError, ValueError):
        return  # no such run: rl-zoo3 says so itself
    stats_path = os.path.join(log_path, env_name)
    hyperparams, _ = get_saved_hyperparams(stats_path)
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    args_file = Path(stats_path) / "args.yml"
    if args_file.is_file():
        saved = yaml.load(args_file.read_text(), Loader=yaml.UnsafeLoader) or {}
        if saved.get("env_kwargs") is not None:
            env_kwargs = dict(saved["env_kwargs"])
    if known.env_kwargs:
        env_kwargs.update(_store_dict(known.env_kwargs))
    env_kwargs.pop("render_mode", None)
    check_env_wrappers(known.env, hyperparams, env_kwargs, algo, source=f"the run's saved config {stats_path}/config.yml")


def register_envs() -> None:
    """Register every env id the shipped zoo configs name: the kitchen (``import sb3_extract``) and the robosuite
    tasks (their module imports robosuite only when an env is made)."""
    import sb3_extract  # noqa: F401

    try:
        from sb3_extract.envs.robosuite_env import register_robosuite_envs
    except ImportError:  # pragma: no cover - an install without that module
        return
    register_robosuite_envs()


def _renders_to_window(env_id: str) -> bool:
    """Whether the env class declares the ``human`` render mode that rl-zoo3's ``enjoy`` asks for by default."""
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    try:
        spec = gym.spec(env_id)
        creator = load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
    except (gym.error.Error, ImportError, AttributeError):
        return True  # unknown here: let rl-zoo3 decide
    return "human" in getattr(creator, "metadata", {}).get("render_modes", ["human"])


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``train``, ``enjoy`` or ``optimize``; return the exit status (2 for a bad command or config)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    quiet_entry_point()  # gymnasium-robotics' Adroit reward notice, and nothing else
    if not argv or argv[0] not in COMMANDS:
        print(f"usage: python -m sb3_extract.zoo {{{','.join(COMMANDS)}}} [rl-zoo3 arguments]\n{__doc__.split(chr(10))[0]}",
              file=sys.stderr)
        return 2
    command, rest = argv[0], argv[1:]
    register_envs()
    register(for_enjoy=command == "enjoy")
    if command == "optimize" and not {"-optimize", "--optimize-hyperparameters"} & set(rest):
        rest.append("--optimize-hyperparameters")
    known = _known_args(rest, command)
    for module in known.gym_packages:
        importlib.import_module(module)
    if known.algo is None:
        known.algo = ALGO
        rest = ["--algo", ALGO, *rest]
    if known.algo == ALGO:
        _use_env_step_evaluations()
    if command == "enjoy" and "--no-render" not in rest and not _renders_to_window(known.env):
        print(f"note: {known.env} has no window to render to: running with --no-render", file=sys.stderr)
        rest.append("--no-render")
    try:
        if command == "enjoy":
            _preflight_enjoy(known, known.algo)
        else:
            if known.conf_file is None:
                known.conf_file = _default_conf(known.algo, known.env)
                if known.conf_file is not None:
                    rest = ["-conf", known.conf_file, *rest]
                    print(f"note: no -conf given: using the default hyperparameters in {known.conf_file} "
                          "(copy the file, edit it and pass -conf FILE.yml to change them)", file=sys.stderr)
            if known.conf_file is not None:
                _preflight_train(known, known.algo)
            elif known.algo == ALGO:
                raise ZooConfigError(
                    f"No zoo config for prior_sac on {known.env}: pass -conf FILE.yml (see {CONFIG_DIR / 'prior_sac.yml'})"
                )
    except ZooConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    if command != "enjoy" and known.storage is not None and "://" in known.storage:
        init_study_storage(known.storage)
    if command == "enjoy":
        from rl_zoo3.enjoy import enjoy as run_zoo  # (rl-zoo3's enjoy module also needs `requests`)
    else:
        from rl_zoo3.train import train as run_zoo

    saved_argv = sys.argv
    sys.argv = [f"sb3_extract.zoo {command}", *rest]
    try:
        run_zoo()
    finally:
        sys.argv = saved_argv
    return 0


if __name__ == "__main__":
    sys.exit(main())
