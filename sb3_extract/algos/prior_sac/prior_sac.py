"""PriorSAC: hybrid discrete-continuous SAC over skills, regularised toward a skill library's priors."""

from __future__ import annotations

import io
import json
import os
import pathlib
import warnings
import zipfile
from collections import deque
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback, ProgressBarCallback
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import open_path
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import polyak_update, safe_mean, should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

from sb3_extract.algos.buffers import SKILL_STEPS_KEY, DictSkillReplayBuffer, SkillReplayBuffer, _SMDPDiscounts
from sb3_extract.algos.losses import (
    KL_REDUCTIONS,
    actor_loss,
    alpha_loss,
    critic_loss,
    critic_target,
    skill_expectation,
    skill_ratio_floor_penalty,
    soft_skill_value,
)
from sb3_extract.algos.prior_sac.policies import (
    CnnSkillPolicy,
    MultiInputSkillPolicy,
    SkillCritic,
    SkillDistribution,
    SkillPolicy,
    SkillPriorPair,
    skill_storage_space,
)
from sb3_extract.library import SkillLibrary
from sb3_extract.wrapper import SkillEnvWrapper

SelfPriorSAC = TypeVar("SelfPriorSAC", bound="PriorSAC")


def concat_obs(first: Any, second: Any) -> Any:
    """Stack two observation batches (tensors or dicts of tensors) along the batch axis."""
    if isinstance(first, dict):
        return {key: th.cat([first[key], second[key]], dim=0) for key in first}
    return th.cat([first, second], dim=0)


class EnvStepProgressBar(ProgressBarCallback):
    """SB3's progress bar, advanced by environment steps (``num_timesteps``) instead of decisions."""

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._last_timesteps = self.model.num_timesteps

    def _on_step(self) -> bool:
        self.pbar.update(self.model.num_timesteps - self._last_timesteps)
        self._last_timesteps = self.model.num_timesteps
        return True


def warn_if_prior_saturated(logits: th.Tensor, max_range: float = 20.0) -> bool:
    """
    Warn when the skill prior's softmax is saturated on most of a batch of states (logit range above ``max_range``
    nats, i.e. other skills below ``e^-20``). The skill policy starts as a copy of the prior; the gradient of its
    skill probabilities is ``pi (1 - pi)``, about 0 there, so its skill choice could never move off the prior's.

    :param logits: the prior's skill logits on a batch, (B, K)
    :return: whether it warned
    """
    if logits.shape[-1] < 2:
        return False
    spread = (logits.max(dim=-1).values - logits.min(dim=-1).values).float()
    saturated = float((spread > max_range).float().mean())
    if saturated <= 0.5:
        return False
    warnings.warn(
        f"The library's skill prior is saturated: on {saturated:.0%} of a batch of states its logits span more than "
        f"{max_range:g} nats (median {float(spread.median()):.0f}). The skill policy starts as a copy of the prior "
        "and a saturated softmax passes no gradient, so PriorSAC cannot learn to choose other skills than the "
        "prior's. Pretrain the library with label smoothing on the skill prior "
        "(skill_prior_smoothing=0.1 in the pretraining config, the default).",
        stacklevel=2,
    )
    return True


def saved_setting_names(path: str | pathlib.Path | io.BufferedIOBase) -> set[str] | None:
    """The attribute names a model zip saved by SB3 stores in its ``data`` (read without its tensors), or None where it
    cannot be read (``load`` then reports the problem). The path is resolved as SB3's ``load`` resolves it (``.zip``
    appended where needed); a file object is left open where it was."""
    try:
        file = open_path(path, "r", verbose=0, suffix="zip")
    except OSError:
        return None
    start = file.tell()
    try:
        with zipfile.ZipFile(file) as archive:
            return set(json.loads(archive.read("data")))
    except (KeyError, ValueError, zipfile.BadZipFile):
        return None
    finally:
        if file is path:
            file.seek(start)
        else:
            file.close()


def refuse_normalized_observations(env: GymEnv | str) -> None:
    """
    Raise a ``ValueError`` when ``env`` is (or wraps) a ``VecNormalize`` with ``norm_obs=True``.

    The skill library's priors ``p_d(d|s)``, ``p_z(z|s,d)`` were fitted on the raw observations of the offline data,
    the policy starts as a copy of them and the KL terms compare against them at every update: under normalised
    observations both would see inputs they were never trained on, silently. ``norm_reward`` alone is harmless (the
    critics alone see rewards).

    :param env: the env given to ``PriorSAC`` (only a ``VecEnv`` can normalise)
    :raises ValueError: with what to use instead
    """
    vec_normalize = unwrap_vec_normalize(env) if isinstance(env, VecEnv) else None
    if vec_normalize is not None and vec_normalize.norm_obs:
        raise ValueError(
            "PriorSAC cannot use VecNormalize(norm_obs=True): the skill library's priors, which the policy starts from "
            "and the KL terms compare against, were fitted on raw observations and would receive normalised ones. "
            "Use VecNormalize(venv, norm_obs=False) (norm_reward=True is fine) or no VecNormalize; in an rl-zoo3 config "
            "write normalize: \"{'norm_obs': False, 'norm_reward': True}\" instead of normalize: true."
        )


class PriorSAC(OffPolicyAlgorithm):
    """
    Prior-regularised hybrid SAC over skills (EXTRACT, Zhang et al., CoRL 2024, https://arxiv.org/abs/2406.17768),
    discrete-SAC style over the skill id (Christodoulou 2019, https://arxiv.org/abs/1910.07207); optionally with one
    argument per skill as in MAPLE (Nasiriany et al. 2022, https://arxiv.org/abs/2110.03655).

    The env must be wrapped by :class:`~sb3_extract.wrapper.SkillEnvWrapper`: its action is a skill ``d`` and
    an argument ``z`` that the library's frozen decoder runs for ``tau`` low-level steps. ``VecNormalize`` may
    normalise rewards but not observations (see :func:`refuse_normalized_observations`). The policy
    ``pi(d, z | s) = pi_d(d|s) pi_z(z|s,d)`` starts as a copy of the priors ``p_d``, ``p_z``. The soft value weights
    the K critic heads exactly over the skills,

    .. math::

        V(s) = \\sum_d \\pi_d(d|s) [ \\min_i Q_{i,d}(s, z_d) - \\alpha_z KL(\\pi_z(.|s,d) \\| p_z(.|s,d)) ]
               - \\alpha_d KL(\\pi_d(.|s) \\| p_d(.|s))

    where, by default (``per_skill_args=False``, the paper's and the authors' single sample), every head is evaluated
    at ONE argument ``z_d = z ~ pi_z(.|s,d')`` of one sampled skill ``d' ~ pi_d(.|s)`` (one critic pass per update;
    only that skill's argument gets the gradient of Q), and with ``per_skill_args=True`` (MAPLE-style) at an argument
    ``z_d ~ pi_z(.|s,d)`` of its own skill (K critic passes: every skill's argument learns from its own head).

    The actor minimises ``-V(s) + sum_d max(0, log f - log(pi_d(d|s) / p_d(d|s)))``, the second term a floor
    ``f = skill_ratio_floor`` under every skill's probability ratio to the prior; each critic regresses
    ``Q_{i,d}(s, z)`` at the STORED ``(d, z)`` on ``y = r + discount (1 - done) V'(s')`` (``V'`` with the target
    critics).

    Defaults are the authors' (``jesbu1/extract``, kitchen): the plain reward sum of the skill and ``discount =
    gamma`` per DECISION (``smdp=False``); ``smdp=True`` gives semi-MDP discounting, ``r = sum_{t<tau} gamma^t r_t``
    and ``discount = gamma^tau``, for which ``gamma`` is per ENV step and must be near ``0.99 ** (1 / mean skill
    length)`` (e.g. 0.9996 for ~25-step skills) to keep the paper's horizon. The KLs are averaged over the K skills
    and the Z argument dims (``kl_reduction="mean"``), the scale the paper's ``alpha_d = 0.1, alpha_z = 0.01`` were
    tuned on; ``"sum"`` gives the true KLs, and ``alpha_d / K, alpha_z / Z`` with it is the same objective. One
    default is not the authors': the floor (``skill_ratio_floor=1e-4``; None removes it), because without it a skill
    softmax that saturates on a wrong skill never comes back (``docs/prior_sac.md``).

    ``total_timesteps``, ``learning_starts``, ``num_timesteps`` and ``time/fps`` count ENVIRONMENT steps (sum of
    ``tau``); ``train_freq``, ``gradient_steps``, ``buffer_size`` and callbacks' ``n_calls`` count decisions.

    With ``overlap_updates`` (default) the updates due after a decision run in a worker thread while the next skill
    executes, so a decision costs about ``max(skill execution, update)`` instead of their sum; runs stay
    deterministic for a fixed seed unless the env draws from torch's or numpy's *global* random generators.

    :param policy: the policy model to use (``SkillPolicy``, ``CnnSkillPolicy``, ``MultiInputSkillPolicy``)
    :param env: the environment, wrapped by ``SkillEnvWrapper`` (can be ``None`` when loading a model)
    :param learning_rate: learning rate of Adam for actor, critics and ``alpha_z``
    :param buffer_size: size of the replay buffer in decisions
    :param learning_starts: number of ENV steps collected with the priors before learning starts
    :param actor_learning_starts: number of ENV steps before the actor (and auto-tuned ``alpha_z``, ``alpha_d``) start to
        learn; from ``learning_starts`` until then only the critics learn, the values of the policy as it starts
        (a copy of the priors), so that the actor's first updates follow a critic that has seen returns instead of
        its random initialisation (0: both from ``learning_starts``, as in SAC)
    :param batch_size: minibatch size of each gradient update
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1)
    :param gamma: the discount per decision (``smdp=False``) or per env step (``smdp=True``: must equal the wrapper's)
    :param train_freq: update the model every ``train_freq`` decisions (or ``(n, "episode")``)
    :param gradient_steps: gradient steps after each rollout (-1: as many as decisions collected)
    :param replay_buffer_class: replay buffer class (default: ``SkillReplayBuffer`` / ``DictSkillReplayBuffer``)
    :param replay_buffer_kwargs: keyword arguments of the replay buffer
    :param optimize_memory_usage: memory-efficient replay buffer variant (see SB3)
    :param alpha_d: weight of ``KL(pi_d || p_d)``; ``"auto"`` (or ``"auto_<init>"``, default init 1.0) tunes it toward
        ``target_kl_d``, so that the skill choice cannot drift from the skill prior (and saturate on one skill) however
        far the critics' values of the skills part
    :param target_kl_d: target of the skill KL ``E_s KL(pi_d || p_d)`` when ``alpha_d`` is auto-tuned, on the scale
        of ``kl_reduction`` (with ``"mean"``, the true KL divided by the number of skills K)
    :param alpha_z: weight of ``KL(pi_z || p_z)``; ``"auto"`` (or ``"auto_<init>"``, default init 1.0) tunes it
        toward ``target_kl`` (SPiRL style)
    :param target_kl: target of the expected argument KL ``E_d KL_z,d`` when ``alpha_z`` is auto-tuned, on the scale
        of ``kl_reduction`` (per argument dim with ``"mean"``)
    :param kl_reduction: ``"mean"`` (the authors' scale) or ``"sum"`` over skills and argument dims (see above)
    :param per_skill_args: evaluate every critic head at its own skill's sampled argument (True, MAPLE-style, K critic
        passes per update), or all heads at the argument of one sampled skill ``d ~ pi_d`` (False, the paper's and the
        authors' version and the default: one pass; with K = 21 kitchen skills 4-5x less wall-clock per env step, and
        not shown worse in RL, see ``docs/benchmarks.md``)
    :param skill_ratio_floor: keep ``pi_d(d|s) >= skill_ratio_floor * p_d(d|s)`` for every skill with a hinge penalty
        in the actor loss (:func:`~sb3_extract.algos.losses.skill_ratio_floor_penalty`, one unit of loss per nat
        below the floor), so that the skill softmax cannot saturate on one skill where the gradients of the value
        and of the KL vanish and no ``alpha_d`` brings it back (default 1e-4, measured on the kitchen in
        ``docs/benchmarks.md``; None: no floor, the authors' objective)
    :param smdp: semi-MDP discounting (see above; default False, the authors' per-decision discount)
    :param target_update_interval: update the target critics every ``target_update_interval`` gradient steps
    :param overlap_updates: run the gradient updates due after a rollout in a worker thread while the next skills
        execute (the simulator and the torch ops release the GIL), instead of between them; off with VecNormalize
    :param library: the skill library (a ``SkillLibrary`` or its path); default: the one of the env's wrapper
    :param stats_window_size: window of episodes (and skills) averaged in the rollout logs
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments of the policy (e.g. ``net_arch`` of the critics)
    :param verbose: verbosity level (0: none, 1: info, 2: debug)
    :param seed: seed of the pseudo random generators
    :param device: device on which the code runs
    :param action_noise: not supported (exploration comes from the stochastic policy); must be None
    :param _init_setup_model: whether to build the networks at construction
    """

    #: settings added after models were saved with PriorSAC, and the value such a model trained with: ``load`` gives
    #: it that value instead of today's default, so that a resumed run goes on with the algorithm it started with
    settings_before_they_existed: ClassVar[dict[str, Any]] = {"skill_ratio_floor": None}

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "SkillPolicy": SkillPolicy,
        "CnnSkillPolicy": CnnSkillPolicy,
        "MultiInputSkillPolicy": MultiInputSkillPolicy,
    }
    policy: SkillPolicy
    actor: SkillPriorPair
    critic: SkillCritic
    critic_target: SkillCritic

    def __init__(
        self,
        policy: str | type[SkillPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 50_000,
        learning_starts: int = 1000,
        actor_learning_starts: int = 0,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        alpha_d: float | str = 0.1,
        alpha_z: float | str = 0.01,
        target_kl: float = 5.0,
        target_kl_d: float = 0.05,
        kl_reduction: str = "mean",
        per_skill_args: bool = False,
        skill_ratio_floor: float | None = 1e-4,
        smdp: bool = False,
        target_update_interval: int = 1,
        overlap_updates: bool = True,
        library: SkillLibrary | str | os.PathLike | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        action_noise: ActionNoise | None = None,
        _init_setup_model: bool = True,
    ):
        if action_noise is not None:
            raise ValueError("PriorSAC explores with its stochastic skill policy: action_noise is not supported")
        if env is not None:
            self._require_skill_env(env)
        super().__init__(
            policy=policy,
            env=env,  # type: ignore[arg-type]  # None when loading
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Dict,),
            support_multi_env=True,
        )
        self.alpha_d = alpha_d if isinstance(alpha_d, str) else float(alpha_d)
        self.target_kl_d = float(target_kl_d)
        if int(actor_learning_starts) < 0:
            raise ValueError(f"actor_learning_starts must be >= 0 (env steps), got {actor_learning_starts}")
        self.actor_learning_starts = int(actor_learning_starts)
        self.alpha_z = alpha_z
        self.target_kl = float(target_kl)
        if kl_reduction not in KL_REDUCTIONS:
            raise ValueError(f"kl_reduction must be one of {KL_REDUCTIONS}, got {kl_reduction!r}")
        self.kl_reduction = kl_reduction
        self.per_skill_args = per_skill_args
        if skill_ratio_floor is not None and not 0.0 < float(skill_ratio_floor) < 1.0:
            raise ValueError(
                f"skill_ratio_floor must lie in (0, 1) (the smallest allowed pi_d / p_d), or be None, got {skill_ratio_floor}"
            )
        self.skill_ratio_floor = None if skill_ratio_floor is None else float(skill_ratio_floor)
        self.smdp = smdp
        self.target_update_interval = target_update_interval
        self.overlap_updates = overlap_updates
        self._update_executor: ThreadPoolExecutor | None = None
        self._pending_gradient_steps = 0
        self._prior_checked = False  # warn_if_prior_saturated runs once, on the first update
        self.library = library
        self.library_path: str | None = None
        self.log_alpha_z: th.Tensor | None = None
        self.alpha_z_optimizer: th.optim.Adam | None = None
        self.log_alpha_d: th.Tensor | None = None
        self.alpha_d_optimizer: th.optim.Adam | None = None
        self.num_decisions = 0
        self._skill_len_buffer: deque = deque(maxlen=stats_window_size)

        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _require_skill_env(env: GymEnv | str) -> None:
        """Raise a ``ValueError`` unless every env is wrapped by ``SkillEnvWrapper`` and none has its observations
        normalised (before SB3 sees its spaces)."""
        refuse_normalized_observations(env)
        if isinstance(env, VecEnv):
            wrapped = all(env.env_is_wrapped(SkillEnvWrapper))
        else:
            wrapped = isinstance(env, gym.Env) and is_wrapped(env, SkillEnvWrapper)
        if not wrapped:
            raise ValueError(
                "PriorSAC needs an env wrapped by sb3_extract.SkillEnvWrapper (skill actions), e.g. "
                "SkillEnvWrapper(Monitor(gym.make(...)), library) or make_vec_env(..., wrapper_class=SkillEnvWrapper, "
                f"wrapper_kwargs=dict(library=path)); got {env}"
            )

    def _check_env(self, env: VecEnv) -> None:
        """The env must be a SkillEnvWrapper env whose discount agrees with ours under semi-MDP discounting."""
        self._require_skill_env(env)
        if self.smdp:
            wrapper_gammas = env.get_attr("gamma")
            if any(not np.isclose(float(g), self.gamma) for g in wrapper_gammas):
                raise ValueError(
                    f"SkillEnvWrapper computes discounted returns with gamma={wrapper_gammas[0]} but PriorSAC uses "
                    f"gamma={self.gamma}: pass SkillEnvWrapper(..., gamma={self.gamma}) or smdp=False"
                )

    def _resolve_library(self) -> SkillLibrary:
        """The library: the explicit ``library=`` argument, else the env's, else the path saved with the model."""
        library = self.library
        if isinstance(library, (str, os.PathLike)):
            library = SkillLibrary.load(library, device="cpu")
        elif library is None and self.env is not None:
            library = self.env.get_attr("library", indices=[0])[0]
        elif library is None and self.library_path is not None:
            library = SkillLibrary.load(self.library_path, device="cpu")
        if not isinstance(library, SkillLibrary):
            raise ValueError(
                "PriorSAC has no skill library: pass an env wrapped by SkillEnvWrapper, or library=<SkillLibrary or "
                "path> (to PriorSAC.load as well when the model was saved with an in-memory library)"
            )
        return library

    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if self.env is not None:
            self._check_env(self.env)
        self.library = self._resolve_library()
        if self.library.path is not None:
            self.library_path = self.library.path
        # the env speaks Dict(skill, arg); policy and buffer use the flat storage space [d, z]
        self.storage_action_space = skill_storage_space(self.library)
        expected_env_space = spaces.Dict(
            {
                "skill": spaces.Discrete(self.library.n_skills),
                "arg": spaces.Box(-self.library.z_max, self.library.z_max, (self.library.z_dim,), dtype=np.float32),
            }
        )
        if self.action_space != expected_env_space:
            raise ValueError(
                f"The env's action space {self.action_space} does not match the skill library "
                f"({self.library.n_skills} skills, z_dim={self.library.z_dim}): use the library the env is wrapped with"
            )

        if self.replay_buffer_class is None:
            obs_is_dict = isinstance(self.observation_space, spaces.Dict)
            self.replay_buffer_class = DictSkillReplayBuffer if obs_is_dict else SkillReplayBuffer
        if self.replay_buffer is None:
            buffer_kwargs = dict(self.replay_buffer_kwargs)
            if issubclass(self.replay_buffer_class, _SMDPDiscounts):
                buffer_kwargs.setdefault("gamma", self.gamma)
                buffer_kwargs.setdefault("smdp", self.smdp)
            self.replay_buffer = self.replay_buffer_class(
                self.buffer_size,
                self.observation_space,
                self.storage_action_space,
                device=self.device,
                n_envs=self.n_envs,
                optimize_memory_usage=self.optimize_memory_usage,
                **buffer_kwargs,
            )

        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.storage_action_space,
            self.lr_schedule,
            library=self.library,
            **self.policy_kwargs,
        )
        self.policy = self.policy.to(self.device)
        self._convert_train_freq()
        self._create_aliases()

        for name in ("alpha_z", "alpha_d"):
            self._setup_kl_weight(name)

    def _setup_kl_weight(self, name: str) -> None:
        """``<name>_tensor`` for a fixed weight (a number); ``log_<name>`` and its ``<name>_optimizer`` for a tuned one
        (``"auto"`` / ``"auto_<init>"``)."""
        value = getattr(self, name)
        if isinstance(value, str):
            if not value.startswith("auto"):
                raise ValueError(f"{name} must be a float, 'auto' or 'auto_<initial value>', got {value!r}")
            init_value = float(value.split("_")[1]) if "_" in value else 1.0
            if init_value <= 0:
                raise ValueError(f"The initial value of {name} must be > 0, got {init_value}")
            log_alpha = th.log(th.full((1,), init_value, device=self.device)).requires_grad_(True)
            setattr(self, f"log_{name}", log_alpha)
            setattr(self, f"{name}_optimizer", th.optim.Adam([log_alpha], lr=self.lr_schedule(1)))
            setattr(self, f"{name}_tensor", None)
            return
        if float(value) < 0:
            raise ValueError(f"{name} must be >= 0, got {value}")
        setattr(self, f"{name}_tensor", th.tensor(float(value), device=self.device))

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    # ------------------------------------------------------------------ update
    def _min_q(self, critic: SkillCritic, obs: Any, dist: SkillDistribution) -> th.Tensor:
        """``min_i Q_{i,d}(s, z_d)`` (B, K): ``z_d ~ pi_z(.|s,d)`` per skill (``per_skill_args``), or every head at the
        argument of one sampled skill."""
        if self.per_skill_args:
            q_values = critic.per_skill(obs, dist.rsample_args())
        else:
            q_values = critic(obs, dist.rsample_arg(dist.sample_skills()))
        return th.stack(q_values, dim=0).min(dim=0).values

    def _kl_weight_step(self, name: str, divergence: th.Tensor, target: float, update: bool) -> th.Tensor:
        """The KL weight ``name`` for this gradient step; a tuned one first takes a step of its dual loss (if
        ``update``)."""
        log_alpha, optimizer = getattr(self, f"log_{name}"), getattr(self, f"{name}_optimizer")
        if optimizer is None or log_alpha is None:
            fixed = getattr(self, f"{name}_tensor")
            assert fixed is not None
            return fixed
        alpha = th.exp(log_alpha.detach()).squeeze()
        if update:
            loss = alpha_loss(log_alpha, divergence.detach(), target)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        return alpha

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        optimizers: list[th.optim.Optimizer] = [self.actor.optimizer, self.critic.optimizer]
        optimizers += [opt for opt in (self.alpha_z_optimizer, self.alpha_d_optimizer) if opt is not None]
        self._update_learning_rate(optimizers)

        actor_losses, critic_losses, kl_skills, kl_args, alpha_zs, alpha_ds, entropies = [], [], [], [], [], [], []
        floor_penalties: list[float] = []
        # the critics alone until actor_learning_starts: they learn the values of the policy as it starts
        update_actor = self.num_timesteps >= self.actor_learning_starts
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            skills = data.actions[:, 0].round().long()
            args = data.actions[:, 1:]

            # pi(.|s), pi(.|s') and the frozen priors in one pass each over [s; s']
            batch = data.actions.shape[0]
            both_obs = concat_obs(data.observations, data.next_observations)
            dist, next_dist = self.actor(both_obs).split(batch)
            next_dist = next_dist.detach()
            with th.no_grad():
                prior, next_prior = self.policy.prior(both_obs).split(batch)
            if not self._prior_checked:
                self._prior_checked = True
                warn_if_prior_saturated(prior.logits)
            # KL_d (B,) and KL_z (B, K), averaged (or summed) over skills and argument dims
            kl_skill, kl_arg = dist.kl(prior, self.kl_reduction)
            expected_kl_arg = skill_expectation(dist.probs.detach(), kl_arg.detach())

            # alpha_z and alpha_d toward their target divergences (SPiRL): L = -log(alpha) (E KL - target)
            alpha_z = self._kl_weight_step("alpha_z", expected_kl_arg, self.target_kl, update_actor)
            alpha_d = self._kl_weight_step("alpha_d", kl_skill, self.target_kl_d, update_actor)
            alpha_zs.append(alpha_z.item())
            alpha_ds.append(alpha_d.item())

            # critic target y = r + discount (1 - done) V'(s'), V' with the target critics
            with th.no_grad():
                next_kl_skill, next_kl_arg = next_dist.kl(next_prior, self.kl_reduction)
                next_q = self._min_q(self.critic_target, data.next_observations, next_dist)
                next_values = soft_skill_value(next_dist.logits, next_q, next_kl_arg, next_kl_skill, alpha_d, alpha_z)
                targets = critic_target(data.rewards, data.dones, discounts, next_values)

            # critic loss on the head of the STORED skill, at the stored argument
            loss_q = critic_loss(self.critic(data.observations, args), skills, targets)
            self.critic.optimizer.zero_grad()
            loss_q.backward()
            self.critic.optimizer.step()

            # actor loss sum_d pi_d [ -min_i Q_i,d(s, z_d) + alpha_z KL_z,d ] + alpha_d KL_d (critics frozen here)
            if update_actor:
                self.critic.requires_grad_(False)
                q_pi = self._min_q(self.critic, data.observations, dist)
                loss_pi = actor_loss(dist.logits, q_pi, kl_arg, kl_skill, alpha_d, alpha_z)
                if self.skill_ratio_floor is not None:
                    floor_penalty = skill_ratio_floor_penalty(dist.logits, prior.logits, self.skill_ratio_floor)
                    loss_pi = loss_pi + floor_penalty
                    floor_penalties.append(floor_penalty.item())
                self.critic.requires_grad_(True)
                self.actor.optimizer.zero_grad()
                loss_pi.backward()
                self.actor.optimizer.step()
                actor_losses.append(loss_pi.item())

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)

            critic_losses.append(loss_q.item())
            kl_skills.append(kl_skill.mean().item())
            kl_args.append(expected_kl_arg.mean().item())
            entropies.append(dist.detach().skill_entropy().mean().item())

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if actor_losses:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
        if floor_penalties:
            self.logger.record("train/skill_floor_penalty", np.mean(floor_penalties))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        self.logger.record("train/kl_skill", np.mean(kl_skills))
        self.logger.record("train/kl_arg", np.mean(kl_args))
        self.logger.record("train/skill_entropy", np.mean(entropies))
        self.logger.record("train/alpha_z", np.mean(alpha_zs))
        self.logger.record("train/alpha_d", np.mean(alpha_ds))

    # ------------------------------------------------------------------ rollouts (env steps, not decisions)
    def learn(
        self: SelfPriorSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "PriorSAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfPriorSAC:
        """
        Train for ``total_timesteps`` ENVIRONMENT steps (the sum of the skills' lengths).

        As ``OffPolicyAlgorithm.learn``: collect ``train_freq`` decisions, then do ``gradient_steps`` updates. With
        ``overlap_updates`` those updates run in a worker thread while the next skills execute in the env (the env
        always steps in the calling thread), so they see the buffer without the decision being executed.
        """
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        assert self.env is not None, "You must set the environment before calling learn()"
        assert isinstance(self.train_freq, TrainFreq)
        overlap = self.overlap_updates and self._vec_normalize_env is None  # VecNormalize stats change while stepping
        self._pending_gradient_steps = 0
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="prior_sac_update") as executor:
            self._update_executor = executor if overlap else None
            try:
                while self.num_timesteps < total_timesteps:
                    rollout = self.collect_rollouts(
                        self.env,
                        train_freq=self.train_freq,
                        callback=callback,
                        learning_starts=self.learning_starts,
                        replay_buffer=self.replay_buffer,  # type: ignore[arg-type]
                        log_interval=log_interval,
                    )
                    if not rollout.continue_training:
                        break
                    if self.num_timesteps > 0 and self.num_timesteps > self.learning_starts:
                        steps = self.gradient_steps if self.gradient_steps >= 0 else rollout.episode_timesteps
                        self._pending_gradient_steps += steps
                        if not overlap:
                            self._run_pending_updates()
                # updates still due when the budget is spent
                self._run_pending_updates()
            finally:
                self._update_executor = None
        callback.on_training_end()
        return self

    def _run_pending_updates(self) -> None:
        if self._pending_gradient_steps > 0:
            steps, self._pending_gradient_steps = self._pending_gradient_steps, 0
            self.train(gradient_steps=steps, batch_size=self.batch_size)

    def _step_env(self, env: VecEnv, actions: np.ndarray) -> Any:
        """``env.step(actions)``, running the due gradient updates in the worker thread meanwhile (if overlapping)."""
        if self._update_executor is None or self._pending_gradient_steps == 0:
            return env.step(actions)
        update = self._update_executor.submit(self._run_pending_updates)
        try:
            return env.step(actions)
        finally:
            update.result()  # re-raises an exception of the update

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        # as SB3's, with a progress bar that counts environment steps
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, EnvStepProgressBar()])
        callback.init_callback(self)
        return callback

    def _sample_action(
        self,
        learning_starts: int,
        action_noise: ActionNoise | None = None,
        n_envs: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flat actions ``[d, z]`` (n_envs, 1 + Z) for the env and the buffer: from the priors during warm-up."""
        assert self._last_obs is not None, "self._last_obs was not set"
        if self.num_timesteps < learning_starts:
            action = self.policy.predict_prior(self._last_obs)
        else:
            action, _ = self.predict(self._last_obs, deterministic=False)
        return action, action

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """
        Collect ``train_freq`` decisions (or episodes) into the replay buffer. Unlike SB3's loop, ``num_timesteps``
        advances by the environment steps each skill took (``info["skill_steps"]``), so schedules, ``learn``'s
        budget, ``time/fps`` and the progress bar are in environment steps.

        :return: the number of decisions collected (used for ``gradient_steps=-1``), episodes, and whether to go on
        """
        if not isinstance(env, VecEnv):
            raise TypeError("collect_rollouts needs a VecEnv")
        if env.num_envs > 1 and train_freq.unit != TrainFrequencyUnit.STEP:
            raise ValueError("With several envs, train_freq must count steps (decisions), not episodes")
        self.policy.set_training_mode(False)
        n_decisions = n_episodes = 0
        callback.on_rollout_start()
        while should_collect_more_steps(train_freq, n_decisions, n_episodes):
            actions, buffer_actions = self._sample_action(learning_starts, action_noise, env.num_envs)
            new_obs, rewards, dones, infos = self._step_env(env, actions)

            skill_steps = [int(info.get(SKILL_STEPS_KEY, 1)) for info in infos]
            self._skill_len_buffer.extend(skill_steps)
            self.num_timesteps += sum(skill_steps)
            self.num_decisions += env.num_envs
            n_decisions += 1

            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(n_decisions * env.num_envs, n_episodes, continue_training=False)

            self._update_info_buffer(infos, dones)
            self._store_transition(replay_buffer, buffer_actions, new_obs, rewards, dones, infos)  # type: ignore[arg-type]
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()

            n_done = int(np.sum(dones))
            for _ in range(n_done):
                n_episodes += 1
                self._episode_num += 1
                if log_interval is not None and self._episode_num % log_interval == 0:
                    self.dump_logs()
        callback.on_rollout_end()
        return RolloutReturn(n_decisions * env.num_envs, n_episodes, continue_training=True)

    def dump_logs(self) -> None:
        self.logger.record("time/env_steps", self.num_timesteps)
        self.logger.record("time/decisions", self.num_decisions)
        if len(self._skill_len_buffer) > 0:
            self.logger.record("rollout/skill_length", safe_mean(list(self._skill_len_buffer)))
        super().dump_logs()

    # ------------------------------------------------------------------ save / load
    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        self._require_skill_env(env)
        super().set_env(env, force_reset=force_reset)
        assert self.env is not None
        self._check_env(self.env)

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """Save the model (without the skill library, which stays its own artifact; its path is stored)."""
        if self.library_path is None:
            warnings.warn(
                "The skill library was never saved: PriorSAC.load will need library=... or an env wrapped with it. "
                "Call library.save(path) first to store its path with the model.",
                stacklevel=2,
            )
        super().save(path, exclude=exclude, include=include)

    @classmethod
    def load(
        cls: type[SelfPriorSAC],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfPriorSAC:
        """SB3's ``load``; a model saved before one of :attr:`settings_before_they_existed` existed gets the value it
        trained with (keyword arguments still override it)."""
        saved = saved_setting_names(path)
        if saved is not None:
            for name, value in cls.settings_before_they_existed.items():
                if name not in saved:
                    kwargs.setdefault(name, value)
        return super().load(
            path, env=env, device=device, custom_objects=custom_objects, print_system_info=print_system_info,
            force_reset=force_reset, **kwargs,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "critic", "critic_target", "library", "_update_executor"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "actor.optimizer", "critic.optimizer"]
        variables = []
        for name in ("alpha_z", "alpha_d"):
            if getattr(self, f"{name}_optimizer") is not None:
                state_dicts.append(f"{name}_optimizer")
                variables.append(f"log_{name}")
            else:
                variables.append(f"{name}_tensor")
        return state_dicts, variables
