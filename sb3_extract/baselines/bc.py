"""Behaviour cloning of an SB3 ``SAC`` actor on offline (observation, action) pairs: the "BC + SAC" baseline.

SB3's SAC actor is a squashed Gaussian: ``u ~ N(mu(s), sigma(s)^2)``, ``a = tanh(u)`` (in the policy's scaled
action space ``[-1, 1]``, mapped to the env's bounds by ``policy.unscale_action``). What is cloned:

* the mean action, by regression of the deterministic action on the dataset action (both scaled to ``[-1, 1]``)

  .. math::  L_\\mu = E_{(s,a)} \\| \\tanh(\\mu(s)) - a \\|^2

  through ``latent_pi`` and ``mu`` (the features extractor too, if it has weights);
* the standard deviation (``fit_log_std=True``), by the Gaussian NLL of the pre-squash target
  ``u = atanh(clip(a, -1 + eps, 1 - eps))`` around the *detached* mean

  .. math::

      L_\\sigma = E \\sum_j \\left[ \\tfrac12 \\left(\\frac{u_j - \\bar\\mu_j(s)}{\\sigma_j(s)}\\right)^2
                  + \\log\\sigma_j(s) \\right]

  on detached features (only the log-std head moves), i.e. ``sigma`` learns the spread of the demonstrations
  around the cloned mean (instead of SAC's initial
  ``sigma ~ 1``, which would start fine-tuning from a near-uniform policy).

The critics are left as initialised and the SAC optimisers are not touched; :func:`make_bc_sac` then returns a SAC
model whose ``learn()`` fine-tunes the cloned actor with SB3's unchanged SAC update.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN

__all__ = ["BCConfig", "behaviour_clone_sac", "dataset_pairs", "make_bc_sac"]


@dataclass(frozen=True)
class BCConfig:
    """Settings of behaviour cloning (unknown keys raise in :meth:`from_dict`)."""

    epochs: int = 20
    """Passes over the (observation, action) pairs."""
    batch_size: int = 256
    """Pairs per gradient step."""
    lr: float = 1e-3
    """Adam learning rate (a separate optimiser: SAC's own optimiser state is left untouched)."""
    fit_log_std: bool = True
    """Also fit the log-std head by the NLL around the detached mean (see the module docstring)."""
    action_eps: float = 1e-3
    """Actions are clipped to ``[-1 + eps, 1 - eps]`` before ``atanh`` in the std loss."""
    seed: int = 0
    """Seed of the shuffling."""

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(f"epochs and batch_size must be >= 1, got {self.epochs} and {self.batch_size}")
        if self.lr <= 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if not 0.0 < self.action_eps < 1.0:
            raise ValueError(f"action_eps must be in (0, 1), got {self.action_eps}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BCConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"Unknown BCConfig keys {unknown}; known keys are {sorted(known)}")
        return cls(**data)


def dataset_pairs(dataset: Any) -> tuple[np.ndarray, np.ndarray]:
    """
    All (observation, action) pairs of a ``TrajectoryDataset``, ``observations[t]`` being the one before ``actions[t]``.

    :return: ``(N, obs_dim)`` and ``(N, act_dim)`` float32 arrays
    :raises ValueError: if the dataset is empty
    """
    if len(dataset) == 0:
        raise ValueError("The dataset has no trajectories: nothing to clone")
    observations = np.concatenate([np.asarray(t.observations, dtype=np.float32) for t in dataset])
    actions = np.concatenate([np.asarray(t.actions, dtype=np.float32) for t in dataset])
    return observations, actions


def behaviour_clone_sac(
    model: Any, observations: np.ndarray, actions: np.ndarray, config: BCConfig | None = None
) -> dict[str, float]:
    """
    Fit ``model``'s actor to the pairs in place (see the module docstring for the two losses).

    :param model: an SB3 ``SAC`` with a Box observation space and gSDE off
    :param observations: ``(N, obs_dim)`` observations
    :param actions: ``(N, act_dim)`` actions in the env's units (scaled to ``[-1, 1]`` here with the policy's bounds)
    :param config: BC settings
    :return: ``{"mean_mse": ..., "std_nll": ..., "mean_mse_before": ..., "steps": ...}`` (MSE over the whole data)
    :raises ValueError: for mismatched shapes or a model with gSDE
    """
    config = config or BCConfig()
    policy = model.policy
    actor = policy.actor
    if getattr(actor, "use_sde", False):
        raise ValueError("behaviour_clone_sac does not support gSDE actors (use_sde=True)")
    obs_shape = tuple(model.observation_space.shape)
    act_dim = int(np.prod(model.action_space.shape))
    observations = np.asarray(observations, dtype=np.float32)
    actions = np.asarray(actions, dtype=np.float32)
    if observations.shape[1:] != obs_shape or actions.ndim != 2 or actions.shape[1] != act_dim:
        raise ValueError(
            f"Pairs have shapes {observations.shape} and {actions.shape}; "
            f"the model expects (N, *{obs_shape}) and (N, {act_dim})"
        )
    if len(observations) != len(actions) or len(observations) == 0:
        raise ValueError(
            f"Need as many observations as actions (and at least one), got {len(observations)} and {len(actions)}"
        )
    device = policy.device
    obs_t = th.as_tensor(observations, device=device)
    target = th.as_tensor(np.clip(policy.scale_action(actions), -1.0, 1.0), device=device)
    pre_squash = th.atanh(target.clamp(-1.0 + config.action_eps, 1.0 - config.action_eps))
    params = list(actor.latent_pi.parameters()) + list(actor.mu.parameters()) + list(actor.features_extractor.parameters())
    if config.fit_log_std:
        params += list(actor.log_std.parameters())
    optimizer = th.optim.Adam(params, lr=config.lr)
    generator = th.Generator().manual_seed(config.seed)

    def full_mse() -> float:
        with th.no_grad():
            mean, _, _ = actor.get_action_dist_params(obs_t)
            return float(((th.tanh(mean) - target) ** 2).sum(dim=1).mean())

    before = full_mse()
    actor.set_training_mode(True)
    steps, nll = 0, float("nan")
    for _ in range(config.epochs):
        for idx in th.randperm(len(obs_t), generator=generator).split(config.batch_size):
            latent = actor.latent_pi(actor.extract_features(obs_t[idx], actor.features_extractor))
            mean = actor.mu(latent)
            loss_mean = ((th.tanh(mean) - target[idx]) ** 2).sum(dim=1).mean()
            loss = loss_mean
            if config.fit_log_std:
                # NLL of u around the detached mean, on detached features: only the log-std head moves
                log_std = th.clamp(actor.log_std(latent.detach()), LOG_STD_MIN, LOG_STD_MAX)
                z = (pre_squash[idx] - mean.detach()) / log_std.exp()
                loss_std = (0.5 * z**2 + log_std).sum(dim=1).mean()
                loss = loss + loss_std
                nll = float(loss_std.detach())
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            steps += 1
    actor.set_training_mode(False)
    return {"mean_mse_before": before, "mean_mse": full_mse(), "std_nll": nll, "steps": float(steps)}


def make_bc_sac(
    env: Any, observations: np.ndarray, actions: np.ndarray, bc_config: BCConfig | None = None, **sac_kwargs: Any
) -> tuple[Any, dict[str, float]]:
    """
    An SB3 ``SAC("MlpPolicy", env, **sac_kwargs)`` whose actor is behaviour-cloned on the pairs.

    :param env: the low-level env (Box observations and actions)
    :param observations: dataset observations
    :param actions: dataset actions
    :param bc_config: BC settings
    :param sac_kwargs: SAC arguments (seed, buffer_size, learning_starts, policy_kwargs, ...)
    :return: the model (ready for ``learn``) and the BC metrics of :func:`behaviour_clone_sac`
    """
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", env, **sac_kwargs)
    metrics = behaviour_clone_sac(model, observations, actions, bc_config)
    return model, metrics
