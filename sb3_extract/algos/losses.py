"""Pure loss functions of PriorSAC (hybrid discrete-continuous SAC regularised toward skill priors).

Shapes use ``B`` for the batch, ``K`` for the number of skills and ``Z`` for the argument size. All functions are
differentiable, have no state and raise a ``ValueError`` when their inputs do not have the documented shapes.

The soft value of a state under the skill policy ``pi(d, z | s) = pi_d(d|s) pi_z(z|s,d)`` regularised toward the
priors ``p_d(d|s)`` and ``p_z(z|s,d)`` is the exact expectation over the ``K`` discrete skills

.. math::

    V(s) = \\sum_d \\pi_d(d|s) \\left[ Q_d(s, z_d) - \\alpha_z \\mathrm{KL}(\\pi_z(.|s,d) \\| p_z(.|s,d)) \\right]
           - \\alpha_d \\mathrm{KL}(\\pi_d(.|s) \\| p_d(.|s)),   z_d \\sim \\pi_z(.|s,d)

(:func:`soft_skill_value`). The actor minimises ``-V(s)`` and the critic regresses on
``y = r + discount * (1 - done) * V'(s')`` computed with the target critics.

**KL reduction.** The divergences are either summed over their categories / dimensions (the true KL, ``"sum"``) or
averaged (``"mean"``: ``KL_d / K`` and ``KL_z / Z``), which is what the authors' code computes and what the paper's
coefficients (kitchen ``alpha_d = 0.1``, ``alpha_z = 0.01``) multiply. The two are the same objective with rescaled
weights: ``alpha * mean-KL == (alpha / K) * sum-KL`` for the skill term and ``(alpha / Z) * sum-KL`` for the argument.
"""

from __future__ import annotations

import math

import torch as th
from torch.nn import functional as F

KL_REDUCTIONS = ("mean", "sum")


def _reduce(terms: th.Tensor, reduction: str) -> th.Tensor:
    if reduction == "sum":
        return terms.sum(dim=-1)
    if reduction == "mean":
        return terms.mean(dim=-1)
    raise ValueError(f"reduction must be one of {KL_REDUCTIONS}, got {reduction!r}")


def _check_shape(name: str, tensor: th.Tensor, shape: tuple[int | None, ...]) -> None:
    """Raise a ``ValueError`` unless ``tensor`` has ``shape`` (``None`` matches any size)."""
    if tensor.dim() != len(shape) or any(
        want is not None and have != want for have, want in zip(tensor.shape, shape, strict=True)
    ):
        expected = "(" + ", ".join("*" if want is None else str(want) for want in shape) + ")"
        raise ValueError(f"{name} must have shape {expected}, got {tuple(tensor.shape)}")


def categorical_kl(logits_q: th.Tensor, logits_p: th.Tensor, reduction: str = "sum") -> th.Tensor:
    """
    Exact KL divergence between two categorical distributions given by unnormalised logits.

    ``KL(q || p) = sum_d q_d (log q_d - log p_d)`` (``reduction="sum"``), or that sum divided by ``K`` (``"mean"``,
    the authors' scale)

    :param logits_q: logits of ``q`` (e.g. the skill policy ``pi_d``), shape (B, K)
    :param logits_p: logits of ``p`` (e.g. the skill prior ``p_d``), shape (B, K)
    :param reduction: ``"sum"`` or ``"mean"`` over the K per-category terms
    :return: the divergence per batch element, shape (B,)
    """
    _check_shape("logits_q", logits_q, (None, None))
    _check_shape("logits_p", logits_p, tuple(logits_q.shape))
    log_q = F.log_softmax(logits_q, dim=-1)
    log_p = F.log_softmax(logits_p, dim=-1)
    return _reduce(log_q.exp() * (log_q - log_p), reduction)


def gaussian_kl(
    mean_q: th.Tensor, log_std_q: th.Tensor, mean_p: th.Tensor, log_std_p: th.Tensor, reduction: str = "sum"
) -> th.Tensor:
    """
    Analytic KL divergence between two diagonal Gaussians, summed (or, with ``reduction="mean"``, averaged) over the
    last (argument) dimension.

    ``KL(q || p) = sum_j [ log sigma_p - log sigma_q + (sigma_q^2 + (mu_q - mu_p)^2) / (2 sigma_p^2) - 1/2 ]``

    PriorSAC applies it to the pre-squash Gaussians over ``u`` (``z = z_max tanh(u / z_max)``): the same bijection
    maps both distributions, so this is also the divergence between the squashed arguments.

    :param mean_q: mean of ``q``, shape (..., Z), e.g. (B, K, Z)
    :param log_std_q: log standard deviation of ``q``, same shape
    :param mean_p: mean of ``p``, same shape
    :param log_std_p: log standard deviation of ``p``, same shape
    :param reduction: ``"sum"`` or ``"mean"`` over the Z dimensions
    :return: the divergence, shape (...), e.g. (B, K)
    """
    if mean_q.dim() < 1:
        raise ValueError(f"mean_q must have at least one dimension (the argument), got shape {tuple(mean_q.shape)}")
    for name, tensor in (("log_std_q", log_std_q), ("mean_p", mean_p), ("log_std_p", log_std_p)):
        _check_shape(name, tensor, tuple(mean_q.shape))
    var_ratio = th.exp(2.0 * (log_std_q - log_std_p))
    mahalanobis = ((mean_q - mean_p) * th.exp(-log_std_p)) ** 2
    return _reduce(log_std_p - log_std_q + 0.5 * (var_ratio + mahalanobis) - 0.5, reduction)


def skill_expectation(probs: th.Tensor, values: th.Tensor) -> th.Tensor:
    """
    Exact expectation of per-skill values under a distribution over the ``K`` skills: ``sum_d probs_d values_d``.

    This is the one place where PriorSAC sums over discrete skills (actor loss, critic target, expected KL).

    :param probs: skill probabilities ``pi_d(d|s)``, shape (B, K)
    :param values: one value per skill, shape (B, K)
    :return: the expectation, shape (B,)
    """
    _check_shape("probs", probs, (None, None))
    _check_shape("values", values, tuple(probs.shape))
    return (probs * values).sum(dim=-1)


def soft_skill_value(
    skill_logits: th.Tensor,
    q_values: th.Tensor,
    kl_arg: th.Tensor,
    kl_skill: th.Tensor,
    alpha_d: float | th.Tensor,
    alpha_z: float | th.Tensor,
) -> th.Tensor:
    """
    Prior-regularised soft value of a state (see the module docstring):

    ``V(s) = sum_d pi_d(d|s) [ Q_d(s, z_d) - alpha_z KL_z,d ] - alpha_d KL_d``

    :param skill_logits: logits of the skill policy ``pi_d(.|s)``, shape (B, K)
    :param q_values: ``Q_d(s, z_d)``: head ``d`` of the (min over twin) critic at the argument sampled for ``d``,
        shape (B, K)
    :param kl_arg: ``KL(pi_z(.|s,d) || p_z(.|s,d))`` per skill, shape (B, K)
    :param kl_skill: ``KL(pi_d(.|s) || p_d(.|s))``, shape (B,)
    :param alpha_d: weight of the skill KL
    :param alpha_z: weight of the argument KL
    :return: the soft value, shape (B,)
    """
    _check_shape("skill_logits", skill_logits, (None, None))
    _check_shape("q_values", q_values, tuple(skill_logits.shape))
    _check_shape("kl_arg", kl_arg, tuple(skill_logits.shape))
    _check_shape("kl_skill", kl_skill, (skill_logits.shape[0],))
    probs = F.softmax(skill_logits, dim=-1)
    return skill_expectation(probs, q_values - alpha_z * kl_arg) - alpha_d * kl_skill


def actor_loss(
    skill_logits: th.Tensor,
    q_values: th.Tensor,
    kl_arg: th.Tensor,
    kl_skill: th.Tensor,
    alpha_d: float | th.Tensor,
    alpha_z: float | th.Tensor,
) -> th.Tensor:
    """
    PriorSAC actor loss, the batch mean of ``-V(s)`` (:func:`soft_skill_value`):

    ``L_pi = E_s [ sum_d pi_d(d|s) [ -Q_d(s, z_d) + alpha_z KL_z,d ] + alpha_d KL_d ]``

    Shapes as in :func:`soft_skill_value`; returns a scalar.
    """
    return -soft_skill_value(skill_logits, q_values, kl_arg, kl_skill, alpha_d, alpha_z).mean()


def skill_ratio_floor_penalty(skill_logits: th.Tensor, prior_logits: th.Tensor, floor: float) -> th.Tensor:
    """
    Hinge penalty that keeps every skill's probability within a ratio ``floor`` of the prior's:

    ``L_floor = E_s sum_d max(0, log(floor) - [log pi_d(d|s) - log p_d(d|s)])``

    zero while ``pi_d(d|s) >= floor * p_d(d|s)`` for every skill. It keeps the skill softmax where its gradients
    live: the KL's and the value's gradients w.r.t. the logit of an unchosen skill scale with that skill's
    probability and vanish once the softmax saturates on one skill, whereas ``d log pi_d(d|s) / d logit_d =
    1 - pi_d(d|s)`` stays near 1 for exactly those skills.

    :param skill_logits: logits of the skill policy ``pi_d(.|s)``, shape (B, K)
    :param prior_logits: logits of the skill prior ``p_d(.|s)`` (no gradient is taken through them), shape (B, K)
    :param floor: the smallest allowed ratio ``pi_d / p_d``, in (0, 1)
    :return: scalar penalty (batch mean)
    """
    _check_shape("skill_logits", skill_logits, (None, None))
    _check_shape("prior_logits", prior_logits, tuple(skill_logits.shape))
    if not 0.0 < floor < 1.0:
        raise ValueError(f"floor must lie in (0, 1), got {floor}")
    log_ratio = F.log_softmax(skill_logits, dim=-1) - F.log_softmax(prior_logits.detach(), dim=-1)
    return F.relu(math.log(floor) - log_ratio).sum(dim=-1).mean()


def critic_target(
    rewards: th.Tensor,
    dones: th.Tensor,
    discounts: th.Tensor | float,
    next_values: th.Tensor,
) -> th.Tensor:
    """
    TD target of the critic: ``y = r + discount * (1 - done) * V'(s')``.

    With semi-MDP discounting ``r`` is the discounted in-skill return and ``discount = gamma ** tau``.

    :param rewards: shape (B, 1)
    :param dones: termination flags (timeouts already removed), shape (B, 1)
    :param discounts: per-transition discounts, shape (B, 1), or one float for all
    :param next_values: soft value of the next state from the target critics, shape (B,)
    :return: the target, shape (B, 1)
    """
    _check_shape("rewards", rewards, (None, 1))
    batch_size = rewards.shape[0]
    _check_shape("dones", dones, (batch_size, 1))
    if isinstance(discounts, th.Tensor):
        _check_shape("discounts", discounts, (batch_size, 1))
    _check_shape("next_values", next_values, (batch_size,))
    return rewards + discounts * (1.0 - dones) * next_values.unsqueeze(-1)


def critic_loss(current_q_values: list[th.Tensor] | tuple[th.Tensor, ...], skills: th.Tensor, targets: th.Tensor) -> th.Tensor:
    """
    Twin-critic regression on the head of the STORED skill:

    ``L_Q = 1/2 sum_i E [ (Q_i,d(s, z) - y)^2 ]`` with ``(d, z)`` the skill and argument taken in the environment.

    :param current_q_values: one tensor of all heads ``Q_i(s, z)`` per critic, each of shape (B, K)
    :param skills: the stored skill ids ``d``, integer tensor of shape (B,) (or (B, 1))
    :param targets: TD targets ``y`` (no gradient), shape (B, 1)
    :return: scalar loss
    """
    if len(current_q_values) == 0:
        raise ValueError("current_q_values must hold at least one critic")
    _check_shape("targets", targets, (None, 1))
    batch_size = targets.shape[0]
    if skills.dim() == 2:
        _check_shape("skills", skills, (batch_size, 1))
        skills = skills.squeeze(-1)
    _check_shape("skills", skills, (batch_size,))
    if skills.dtype.is_floating_point:
        raise ValueError(f"skills must be an integer tensor of skill ids, got dtype {skills.dtype}")
    index = skills.long().unsqueeze(-1)
    loss = th.zeros((), device=targets.device)
    for i, q_values in enumerate(current_q_values):
        _check_shape(f"current_q_values[{i}]", q_values, (batch_size, None))
        if skills.numel() > 0 and (int(skills.min()) < 0 or int(skills.max()) >= q_values.shape[1]):
            raise ValueError(f"skill ids must lie in [0, {q_values.shape[1] - 1}], got {skills.min()}..{skills.max()}")
        loss = loss + F.mse_loss(q_values.gather(1, index), targets)
    return 0.5 * loss


def alpha_loss(log_alpha: th.Tensor, divergence: th.Tensor, target_divergence: float) -> th.Tensor:
    """
    Dual loss that tunes a KL weight toward a target divergence (SPiRL-style, as SAC tunes its entropy weight):

    ``L_alpha = -log(alpha) * (E[KL] - target)``: ``alpha`` grows while the policy strays further than ``target``.

    :param log_alpha: the learned log weight, shape (1,) or ()
    :param divergence: the divergence per batch element (no gradient is taken through it), shape (B,)
    :param target_divergence: the target divergence
    :return: scalar loss
    """
    if log_alpha.numel() != 1:
        raise ValueError(f"log_alpha must hold one value, got shape {tuple(log_alpha.shape)}")
    _check_shape("divergence", divergence, (None,))
    return -(log_alpha.reshape(()) * (divergence.detach() - target_divergence)).mean()
