"""PriorSAC losses against a small case computed by hand (K = 2 skills, Z = 2 argument dims)."""

import math

import pytest
import torch as th

from sb3_extract.algos.losses import (
    actor_loss,
    alpha_loss,
    categorical_kl,
    critic_loss,
    critic_target,
    gaussian_kl,
    skill_expectation,
    skill_ratio_floor_penalty,
    soft_skill_value,
)

th.set_num_threads(1)

# pi_d = (0.75, 0.25), p_d = (0.5, 0.5)
PI_LOGITS = th.log(th.tensor([[0.75, 0.25]]))
PRIOR_LOGITS = th.zeros(1, 2)


def test_categorical_kl_by_hand():
    # 0.75 ln(0.75 / 0.5) + 0.25 ln(0.25 / 0.5)
    expected = 0.75 * math.log(1.5) + 0.25 * math.log(0.5)
    kl = categorical_kl(PI_LOGITS, PRIOR_LOGITS)
    assert kl.shape == (1,)
    assert kl.item() == pytest.approx(expected, abs=1e-6)
    assert kl.item() == pytest.approx(0.1308120, abs=1e-6)
    # logits are unnormalised: a constant shift changes nothing
    assert categorical_kl(PI_LOGITS + 3.0, PRIOR_LOGITS - 1.0).item() == pytest.approx(expected, abs=1e-6)
    assert categorical_kl(PRIOR_LOGITS, PRIOR_LOGITS).item() == pytest.approx(0.0, abs=1e-7)


def test_gaussian_kl_is_summed_over_dims():
    # dim 1: q = N(1, 1), p = N(0, 1): (1 + 1) / 2 - 1/2 = 0.5
    # dim 2: q = N(0, 2^2), p = N(0, 1): -ln 2 + 4 / 2 - 1/2 = 1.5 - ln 2
    mean_q = th.tensor([[1.0, 0.0]])
    log_std_q = th.tensor([[0.0, math.log(2.0)]])
    zeros = th.zeros(1, 2)
    kl = gaussian_kl(mean_q, log_std_q, zeros, zeros)
    assert kl.shape == (1,)
    assert kl.item() == pytest.approx(0.5 + 1.5 - math.log(2.0), abs=1e-6)
    # (B, K, Z) -> (B, K); equal Gaussians give 0
    batch = th.randn(3, 2, 4)
    assert th.allclose(gaussian_kl(batch, batch * 0.1, batch, batch * 0.1), th.zeros(3, 2), atol=1e-6)
    assert gaussian_kl(batch, batch, batch, batch).shape == (3, 2)


def test_mean_reduction_by_hand():
    # the authors' scale: the per-category / per-dimension KL terms averaged, K = 2 and Z = 2 here
    categorical = 0.75 * math.log(1.5) + 0.25 * math.log(0.5)
    assert categorical_kl(PI_LOGITS, PRIOR_LOGITS, "mean").item() == pytest.approx(categorical / 2, abs=1e-6)
    mean_q = th.tensor([[1.0, 0.0]])
    log_std_q = th.tensor([[0.0, math.log(2.0)]])
    zeros = th.zeros(1, 2)
    assert gaussian_kl(mean_q, log_std_q, zeros, zeros, "mean").item() == pytest.approx((2.0 - math.log(2.0)) / 2, abs=1e-6)
    # alpha * mean-KL == (alpha / K) * sum-KL: the same soft value
    q_values, mean, log_std = th.tensor([[2.0, -1.0]]), th.randn(1, 2, 3), th.randn(1, 2, 3).clamp(-1, 1)
    prior = th.zeros(1, 2, 3)
    kl_sum = gaussian_kl(mean, log_std, prior, prior)
    kl_mean = gaussian_kl(mean, log_std, prior, prior, "mean")
    v_mean = soft_skill_value(PI_LOGITS, q_values, kl_mean, categorical_kl(PI_LOGITS, PRIOR_LOGITS, "mean"), 0.1, 0.01)
    v_sum = soft_skill_value(PI_LOGITS, q_values, kl_sum, categorical_kl(PI_LOGITS, PRIOR_LOGITS), 0.1 / 2, 0.01 / 3)
    assert th.allclose(v_mean, v_sum, atol=1e-6)
    with pytest.raises(ValueError, match="reduction"):
        categorical_kl(PI_LOGITS, PRIOR_LOGITS, "batchmean")


def test_soft_value_and_actor_loss_by_hand():
    q_values = th.tensor([[2.0, -1.0]])
    kl_arg = th.tensor([[1.0, 3.0]])
    kl_skill = th.tensor([0.2])
    # 0.75 (2 - 0.5 * 1) + 0.25 (-1 - 0.5 * 3) - 0.1 * 0.2 = 1.125 - 0.625 - 0.02
    value = soft_skill_value(PI_LOGITS, q_values, kl_arg, kl_skill, alpha_d=0.1, alpha_z=0.5)
    assert value.shape == (1,)
    assert value.item() == pytest.approx(0.48, abs=1e-6)
    assert actor_loss(PI_LOGITS, q_values, kl_arg, kl_skill, 0.1, 0.5).item() == pytest.approx(-0.48, abs=1e-6)
    assert skill_expectation(th.tensor([[0.75, 0.25]]), q_values).item() == pytest.approx(1.25)


def test_actor_loss_gradient_moves_toward_better_skill():
    logits = PI_LOGITS.clone().requires_grad_(True)
    loss = actor_loss(logits, th.tensor([[0.0, 10.0]]), th.zeros(1, 2), th.zeros(1), 0.1, 0.01)
    loss.backward()
    assert logits.grad is not None
    # descending the loss raises the logit of skill 1 (higher Q) and lowers skill 0
    assert logits.grad[0, 1] < 0 < logits.grad[0, 0]


def test_skill_ratio_floor_penalty_by_hand():
    # pi_d / p_d = (1.5, 0.5): no skill is below a floor of 0.25; with a floor of 0.6 skill 1 is ln(0.6 / 0.5) nats below
    assert skill_ratio_floor_penalty(PI_LOGITS, PRIOR_LOGITS, 0.25).item() == 0.0
    assert skill_ratio_floor_penalty(PI_LOGITS, PRIOR_LOGITS, 0.6).item() == pytest.approx(math.log(0.6 / 0.5), abs=1e-6)
    with pytest.raises(ValueError, match="floor"):
        skill_ratio_floor_penalty(PI_LOGITS, PRIOR_LOGITS, 1.0)
    with pytest.raises(ValueError, match="prior_logits"):
        skill_ratio_floor_penalty(PI_LOGITS, th.zeros(1, 3), 0.5)


def test_skill_ratio_floor_keeps_a_saturated_softmax_recoverable():
    # pi_d saturated on skill 0 (50 nats), the prior on skill 1: the KL's gradient w.r.t. the logits is ~e^-50, the
    # floor's on skill 1 is ~1, toward the prior
    logits = th.tensor([[50.0, 0.0, 0.0]], requires_grad=True)
    prior = th.log(th.tensor([[0.05, 0.9, 0.05]]))
    categorical_kl(logits, prior).sum().backward()
    assert logits.grad is not None and logits.grad.abs().max().item() < 1e-15
    logits.grad = None
    skill_ratio_floor_penalty(logits, prior, 1e-4).backward()
    assert logits.grad is not None
    assert logits.grad[0, 1].item() == pytest.approx(-1.0, abs=1e-6)  # descending raises the prior's skill
    assert logits.grad[0, 0].item() == pytest.approx(2.0, abs=1e-6)  # and lowers the saturated one


def test_critic_target_by_hand():
    rewards = th.tensor([[1.0], [1.0]])
    dones = th.tensor([[0.0], [1.0]])
    discounts = th.tensor([[0.9**3], [0.9**3]])
    next_values = th.tensor([0.48, 0.48])
    target = critic_target(rewards, dones, discounts, next_values)
    assert target.shape == (2, 1)
    assert target[0, 0].item() == pytest.approx(1.0 + 0.729 * 0.48, abs=1e-6)
    assert target[1, 0].item() == pytest.approx(1.0, abs=1e-6)
    assert critic_target(rewards, dones, 0.5, next_values)[0, 0].item() == pytest.approx(1.24)


def test_critic_loss_uses_stored_skill_head():
    q1 = th.tensor([[1.0, 2.0], [3.0, 4.0]])
    q2 = th.tensor([[0.0, 5.0], [1.0, 5.0]])
    skills = th.tensor([1, 0])
    targets = th.tensor([[1.0], [2.0]])
    # q1 heads (2, 3): errors (1, 1) -> mse 1;  q2 heads (5, 1): errors (4, -1) -> mse 8.5;  0.5 (1 + 8.5)
    assert critic_loss([q1, q2], skills, targets).item() == pytest.approx(4.75)
    # the other heads would give a different value
    assert critic_loss([q1, q2], 1 - skills, targets).item() != pytest.approx(4.75)
    assert critic_loss([q1, q2], skills.unsqueeze(1), targets).item() == pytest.approx(4.75)


def test_alpha_loss_raises_alpha_when_kl_above_target():
    log_alpha = th.tensor([math.log(0.5)], requires_grad=True)
    loss = alpha_loss(log_alpha, th.tensor([6.0, 8.0]), target_divergence=5.0)
    assert loss.item() == pytest.approx(-math.log(0.5) * 2.0, abs=1e-6)
    loss.backward()
    assert log_alpha.grad is not None and log_alpha.grad.item() == pytest.approx(-2.0)


def test_shape_errors():
    with pytest.raises(ValueError, match="logits_p"):
        categorical_kl(th.zeros(2, 3), th.zeros(2, 4))
    with pytest.raises(ValueError, match="log_std_p"):
        gaussian_kl(th.zeros(2, 3), th.zeros(2, 3), th.zeros(2, 3), th.zeros(2, 2))
    with pytest.raises(ValueError, match="kl_skill"):
        soft_skill_value(th.zeros(2, 3), th.zeros(2, 3), th.zeros(2, 3), th.zeros(2, 3), 0.1, 0.1)
    with pytest.raises(ValueError, match="next_values"):
        critic_target(th.zeros(2, 1), th.zeros(2, 1), 0.9, th.zeros(2, 1))
    with pytest.raises(ValueError, match="integer"):
        critic_loss([th.zeros(2, 2)], th.zeros(2), th.zeros(2, 1))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        critic_loss([th.zeros(2, 2)], th.tensor([0, 2]), th.zeros(2, 1))
