"""Policies of PriorSAC: a hybrid skill policy initialised from a skill library's priors, and twin skill critics.

The policy acts in the flat storage space ``Box(1 + z_dim)`` = ``[d, z_1..z_n]`` (skill id as a float in column 0),
which :class:`~sb3_extract.wrapper.SkillEnvWrapper` and SB3's VecEnvs accept as an action.

* actor ``pi(d, z | s) = pi_d(d|s) pi_z(z|s,d)``: trainable copies of the library's ``SkillPrior`` and
  ``ArgumentPrior``; ``z = z_max tanh(u / z_max)`` with ``u ~ N(mean_d(s), std_d(s))``;
* priors ``p_d(d|s)``, ``p_z(z|s,d)``: frozen copies (no gradient, always in eval mode);
* critics ``Q_i(s, z) -> R^K``, one head per skill, and their Polyak-averaged targets.

Observations are passed to the networks raw (uint8 images are scaled inside :class:`~sb3_extract.nets.ObsEncoder`),
exactly as the priors saw them in pretraining.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_extract.algos.losses import categorical_kl, gaussian_kl
from sb3_extract.library import SkillLibrary
from sb3_extract.nets import ObsEncoder, ObsSpec, check_obs_spec


def skill_storage_space(library: SkillLibrary) -> spaces.Box:
    """The flat action space ``Box(1 + z_dim)`` used inside PriorSAC: ``[d, z]`` with ``d`` in ``[0, K - 1]``."""
    low = np.concatenate([[0.0], np.full(library.z_dim, -library.z_max)]).astype(np.float32)
    high = np.concatenate([[library.n_skills - 1.0], np.full(library.z_dim, library.z_max)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


@dataclass
class SkillDistribution:
    """``pi_d(d|s) pi_z(z|s,d)`` for a batch: logits (B, K) and pre-squash Gaussians over ``u``, each (B, K, Z)."""

    logits: th.Tensor
    mean: th.Tensor
    log_std: th.Tensor
    z_max: float

    @property
    def probs(self) -> th.Tensor:
        """(B, K)"""
        return th.softmax(self.logits, dim=-1)

    def squash(self, u: th.Tensor) -> th.Tensor:
        """``z = z_max tanh(u / z_max)``: a smooth map of R onto (-z_max, z_max), the identity near 0."""
        return self.z_max * th.tanh(u / self.z_max)

    def sample_skills(self) -> th.Tensor:
        """``d ~ pi_d``: (B,) long"""
        return th.distributions.Categorical(logits=self.logits).sample()

    def rsample_args(self) -> th.Tensor:
        """Reparameterised argument for EVERY skill, ``z_d ~ pi_z(.|s,d)``: (B, K, Z)"""
        return self.squash(self.mean + self.log_std.exp() * th.randn_like(self.mean))

    def rsample_arg(self, skills: th.Tensor) -> th.Tensor:
        """Reparameterised argument of the given skills (B,): (B, Z)"""
        rows = th.arange(skills.shape[0], device=skills.device)
        mean, log_std = self.mean[rows, skills], self.log_std[rows, skills]
        return self.squash(mean + log_std.exp() * th.randn_like(mean))

    def sample(self) -> tuple[th.Tensor, th.Tensor]:
        """``(d, z) ~ pi``: (B,) long and (B, Z)"""
        skills = self.sample_skills()
        return skills, self.rsample_arg(skills)

    def mode(self) -> tuple[th.Tensor, th.Tensor]:
        """Deterministic action: most likely skill and the squashed mean of its argument."""
        skills = self.logits.argmax(dim=-1)
        rows = th.arange(skills.shape[0], device=skills.device)
        return skills, self.squash(self.mean[rows, skills])

    def split(self, size: int) -> tuple[SkillDistribution, SkillDistribution]:
        """The first ``size`` rows and the rest (e.g. a forward pass over observations and next observations)."""
        first = SkillDistribution(self.logits[:size], self.mean[:size], self.log_std[:size], self.z_max)
        rest = SkillDistribution(self.logits[size:], self.mean[size:], self.log_std[size:], self.z_max)
        return first, rest

    def detach(self) -> SkillDistribution:
        return SkillDistribution(self.logits.detach(), self.mean.detach(), self.log_std.detach(), self.z_max)

    def skill_entropy(self) -> th.Tensor:
        """``H(pi_d(.|s)) = -sum_d pi_d log pi_d`` (B,), in nats."""
        log_probs = th.log_softmax(self.logits, dim=-1)
        return -(log_probs.exp() * log_probs).sum(-1)

    def kl(self, prior: SkillDistribution, reduction: str = "sum") -> tuple[th.Tensor, th.Tensor]:
        """``KL(pi_d || p_d)`` (B,) and ``KL(pi_z(.|s,d) || p_z(.|s,d))`` for every skill (B, K), summed over the K
        skills and the Z argument dims, or averaged over them (``reduction="mean"``, see :mod:`sb3_extract.algos.losses`)."""
        return (
            categorical_kl(self.logits, prior.logits, reduction),
            gaussian_kl(self.mean, self.log_std, prior.mean, prior.log_std, reduction),
        )


class SkillPriorPair(nn.Module):
    """A skill prior and an argument prior evaluated together: ``obs -> SkillDistribution``.

    :param skill_prior: module ``obs -> logits (B, K)`` (a copy is taken)
    :param arg_prior: module ``obs -> (mean, log_std)``, each (B, K, Z) (a copy is taken)
    :param z_max: bound of the squashed argument
    :param trainable: whether the copies receive gradients (the actor) or not (the frozen priors)
    """

    optimizer: th.optim.Optimizer

    def __init__(self, skill_prior: nn.Module, arg_prior: nn.Module, z_max: float, trainable: bool) -> None:
        super().__init__()
        self.skill_net = copy.deepcopy(skill_prior)
        self.arg_net = copy.deepcopy(arg_prior)
        self.z_max = float(z_max)
        self.trainable = trainable
        self.requires_grad_(trainable)
        if not trainable:
            self.eval()

    def train(self, mode: bool = True) -> SkillPriorPair:
        # the frozen priors stay in eval mode whatever the policy does (dropout / batch norm must not change them)
        return super().train(mode and self.trainable)

    def forward(self, obs: PyTorchObs) -> SkillDistribution:
        mean, log_std = self.arg_net(obs)
        return SkillDistribution(self.skill_net(obs), mean, log_std, self.z_max)


class SkillQNetwork(nn.Module):
    """One critic ``Q(s, z) -> R^K``; the argument joins at hidden layer ``j = arg_layer`` of ``net_arch``:

    ``h = f(s)`` (MLP of ``net_arch[:j]``, empty for ``j = 0``),  ``g = relu(W_h h + W_z z + b)`` (width
    ``net_arch[j]``),  ``g' = m(g)`` (MLP of ``net_arch[j+1:]``),  ``Q = W_q g' + c``

    ``j = 0`` is the authors' critic (state and argument at the input); ``j = len(net_arch) - 1`` takes the argument
    at the last hidden layer, as DDPG's critic takes its action late (Lillicrap et al. 2016), which is cheaper: all K
    skills at their own arguments cost one pass of ``f`` plus K passes of what follows layer ``j``.
    """

    def __init__(
        self,
        in_dim: int,
        n_skills: int,
        z_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module],
        arg_layer: int = 0,
    ) -> None:
        super().__init__()
        if not 0 <= arg_layer < len(net_arch):
            raise ValueError(
                f"arg_layer must index a hidden layer of net_arch {net_arch}: 0..{len(net_arch) - 1}, got {arg_layer}"
            )
        self.trunk = nn.Sequential(*create_mlp(in_dim, -1, list(net_arch[:arg_layer]), activation_fn))
        trunk_dim = net_arch[arg_layer - 1] if arg_layer > 0 else in_dim
        self.state_in = nn.Linear(trunk_dim, net_arch[arg_layer])
        self.arg_in = nn.Linear(z_dim, net_arch[arg_layer], bias=False)
        self.activation = activation_fn()
        self.tail = nn.Sequential(*create_mlp(net_arch[arg_layer], -1, list(net_arch[arg_layer + 1 :]), activation_fn))
        self.head = nn.Linear(net_arch[-1], n_skills)

    def forward(self, features: th.Tensor, z: th.Tensor) -> th.Tensor:
        """All heads at one argument per state: features (B, F), z (B, Z) -> (B, K)"""
        return self.head(self.tail(self.activation(self.state_in(self.trunk(features)) + self.arg_in(z))))

    def per_skill(self, features: th.Tensor, z: th.Tensor) -> th.Tensor:
        """Head d at argument z_d: features (B, F), z (B, K, Z) -> (B, K)"""
        hidden = self.activation(self.state_in(self.trunk(features)).unsqueeze(1) + self.arg_in(z))  # (B, K, H)
        return th.einsum("bkh,kh->bk", self.tail(hidden), self.head.weight) + self.head.bias


class SkillCritic(nn.Module):
    """Twin critics ``Q_i(s, z) -> R^K`` (one head per skill, see :class:`SkillQNetwork`) over one observation encoder.

    :param obs_spec: observation spec of the library
    :param n_skills: number of skills K
    :param z_dim: argument size Z
    :param net_arch: hidden layer sizes of each Q network
    :param activation_fn: activation between hidden layers
    :param n_critics: number of critics (2 for clipped double Q)
    :param image_features_dim: output size of the conv encoder for image observations
    :param arg_layer: index of the hidden layer where the argument joins (0: at the input; see :class:`SkillQNetwork`)
    """

    optimizer: th.optim.Optimizer

    def __init__(
        self,
        obs_spec: ObsSpec,
        n_skills: int,
        z_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        image_features_dim: int = 128,
        arg_layer: int = 0,
    ) -> None:
        super().__init__()
        if n_critics < 1:
            raise ValueError(f"n_critics must be >= 1, got {n_critics}")
        if len(net_arch) < 1 or any(int(size) < 1 for size in net_arch):
            raise ValueError(f"net_arch must be a non-empty list of positive hidden sizes, e.g. [256, 256]; got {net_arch}")
        self.n_skills, self.z_dim = n_skills, z_dim
        self.encoder = ObsEncoder(obs_spec, image_features_dim)
        self.q_networks: list[SkillQNetwork] = nn.ModuleList(  # type: ignore[assignment]
            [
                SkillQNetwork(self.encoder.out_dim, n_skills, z_dim, list(net_arch), activation_fn, arg_layer)
                for _ in range(n_critics)
            ]
        )

    def forward(self, obs: PyTorchObs, z: th.Tensor) -> tuple[th.Tensor, ...]:
        """All heads at one argument per state: ``z`` (B, Z) -> one (B, K) tensor per critic."""
        features = self.encoder(obs)
        return tuple(q_net(features, z) for q_net in self.q_networks)

    def per_skill(self, obs: PyTorchObs, z: th.Tensor) -> tuple[th.Tensor, ...]:
        """``Q_i,d(s, z_d)`` with one argument per skill: ``z`` (B, K, Z) -> one (B, K) tensor per critic."""
        features = self.encoder(obs)
        return tuple(q_net.per_skill(features, z) for q_net in self.q_networks)


class SkillPolicy(BasePolicy):
    """
    Policy of PriorSAC for vector observations: actor and frozen priors copied from a ``SkillLibrary``, twin critics.

    :param observation_space: observation space (must match the library's observation spec)
    :param action_space: flat storage space ``Box(1 + z_dim)`` (see :func:`skill_storage_space`)
    :param lr_schedule: learning rate schedule (the initial value sets the optimizers' learning rate)
    :param library: the skill library whose priors initialise the actor (given by PriorSAC, not saved)
    :param net_arch: hidden layer sizes of the critics (default: the authors' five layers of 256)
    :param arg_layer: hidden layer of the critics where the argument joins the state (default 0, at the input, as the
        authors'; ``len(net_arch) - 1`` is cheaper, see :class:`SkillQNetwork`)
    :param activation_fn: activation of the critics
    :param n_critics: number of critics
    :param optimizer_class: optimizer of actor and critics
    :param optimizer_kwargs: extra arguments of the optimizer (default for Adam: ``{"fused": True}``)
    """

    #: observation spec type this policy class is meant for (None: any)
    expected_obs_type: str | None = "vector"
    actor: SkillPriorPair
    prior: SkillPriorPair
    critic: SkillCritic
    critic_target: SkillCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        library: SkillLibrary | None = None,
        net_arch: list[int] | None = None,
        arg_layer: int = 0,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if optimizer_kwargs is None and optimizer_class is th.optim.Adam:
            # the fused Adam step is ~4x faster on CPU, where small updates are dominated by per-tensor overhead
            optimizer_kwargs = {"fused": True}
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=False,
            normalize_images=False,  # the encoders scale uint8 images themselves
        )
        if library is None:
            raise ValueError(f"{type(self).__name__} needs the skill library (PriorSAC passes it): library=None")
        check_obs_spec(library.obs_spec, observation_space)
        kind = library.obs_spec["type"]
        if self.expected_obs_type is not None and kind != self.expected_obs_type:
            suggestion = {"vector": "SkillPolicy", "image": "CnnSkillPolicy", "dict": "MultiInputSkillPolicy"}[kind]
            raise ValueError(
                f"{type(self).__name__} is for {self.expected_obs_type} observations but the library's priors take "
                f"{kind} observations: use {suggestion!r}"
            )
        expected_space = skill_storage_space(library)
        if not isinstance(action_space, spaces.Box) or action_space.shape != expected_space.shape:
            raise ValueError(f"action_space must be the flat skill space {expected_space}, got {action_space}")
        self.net_arch = [256] * 5 if net_arch is None else list(net_arch)
        self.arg_layer = int(arg_layer)
        self.activation_fn = activation_fn
        self.n_critics = n_critics
        self.n_skills, self.z_dim, self.z_max = library.n_skills, library.z_dim, library.z_max
        self.obs_spec = library.obs_spec
        self._build(library, lr_schedule)

    def _build(self, library: SkillLibrary, lr_schedule: Schedule) -> None:
        model = library.model
        self.actor = SkillPriorPair(model.skill_prior, model.arg_prior, library.z_max, trainable=True)
        self.prior = SkillPriorPair(model.skill_prior, model.arg_prior, library.z_max, trainable=False)
        critic_kwargs = dict(
            obs_spec=library.obs_spec,
            n_skills=library.n_skills,
            z_dim=library.z_dim,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            image_features_dim=library.config.image_features_dim,
            arg_layer=self.arg_layer,
        )
        self.critic = SkillCritic(**critic_kwargs)  # type: ignore[arg-type]
        self.critic_target = SkillCritic(**critic_kwargs)  # type: ignore[arg-type]
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.critic_target.train(False)
        self.actor.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.critic.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            arg_layer=self.arg_layer,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        self.actor.train(mode)
        self.critic.train(mode)
        self.training = mode

    @staticmethod
    def to_flat(skills: th.Tensor, z: th.Tensor) -> th.Tensor:
        """(B,) skill ids and (B, Z) arguments -> (B, 1 + Z) flat actions ``[d, z]``."""
        return th.cat([skills.to(z.dtype).unsqueeze(-1), z], dim=-1)

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        dist = self.actor(observation)
        skills, z = dist.mode() if deterministic else dist.sample()
        return self.to_flat(skills, z)

    def predict_prior(self, observation: np.ndarray | dict[str, np.ndarray], deterministic: bool = False) -> np.ndarray:
        """Flat actions from the frozen PRIORS ``p_d(d|s) p_z(z|s,d)``: sampled (the warm-up policy) or their mode.

        :param observation: a batch of observations (n_envs, ...) as a VecEnv returns them
        :param deterministic: the most likely skill and the squashed mean of its argument instead of a sample
        :return: flat actions (n_envs, 1 + Z)
        """
        obs_tensor, _ = self.obs_to_tensor(observation)
        with th.no_grad():
            dist = self.prior(obs_tensor)
            skills, z = dist.mode() if deterministic else dist.sample()
        return self.to_flat(skills, z).cpu().numpy().reshape((-1, *self.action_space.shape))  # type: ignore[misc]


class CnnSkillPolicy(SkillPolicy):
    """:class:`SkillPolicy` for image observations (channels-first uint8 frames, stacked frames on the channels)."""

    expected_obs_type = "image"


class MultiInputSkillPolicy(SkillPolicy):
    """:class:`SkillPolicy` for Dict observations (e.g. an image plus a language embedding)."""

    expected_obs_type = "dict"
