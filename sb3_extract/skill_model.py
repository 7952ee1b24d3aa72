"""The skill model of EXTRACT: a beta-VAE over skill segments plus a discrete skill prior and an argument prior.

For a segment of skill ``d`` with actions ``a_1..a_T`` starting in state ``s_1``:

* argument encoder ``q(z | a_1..a_T, d)`` (LSTM), ``z`` in ``R^{z_dim}``;
* LSTM decoder ``p(a_t, l_t | z, d)`` predicting the action and the progress ``l_t = t / T`` (optionally
  autoregressive, ``p(a_t, l_t | z, d, a_{<t})`` with teacher forcing);
* skill prior ``p_d(d | s_1)`` (categorical) and argument prior ``p_z(z | s_1, d)`` (one diagonal Gaussian per skill).

The loss (all terms masked so that padding never enters):

.. math::

    L = \\underbrace{\\|a - \\hat a\\|^2}_{recon} + \\underbrace{(l - \\hat l)^2}_{progress}
        + \\beta\\, KL(q(z|a,d) \\| N(0, I)) - \\sum_k \\tilde y_k \\log p_d(k | s_1) - \\log p_z(\\bar z | s_1, d),
    \\qquad \\tilde y = (1 - \\epsilon)\\, \\mathrm{onehot}(d) + \\epsilon / K

where ``\\bar z`` is a stop-gradient sample of ``q`` and ``\\epsilon`` the skill prior's label smoothing
(``skill_prior_smoothing``; 0 gives the paper's ``-\\log p_d(d | s_1)``). ``n_skills=1``, ``use_progress=False`` and
a fixed segment length give the SPiRL baseline with the same machinery.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import torch as th
import torch.nn.functional as F
from torch import nn

from sb3_extract.nets import ObsEncoder, ObsSpec, TensorObs, mlp

LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0


@dataclass(frozen=True)
class SkillModelConfig:
    """Architecture and loss weights of the skill model (the defaults are the paper's)."""

    action_dim: int
    """Dimension of the low-level action."""
    obs_spec: ObsSpec
    """Observation spec of the priors' input (see :mod:`sb3_extract.nets`)."""
    n_skills: int = 8
    """Number of discrete skills K (clusters)."""
    z_dim: int = 5
    """Dimension of the continuous skill argument z."""
    hidden_dim: int = 128
    """Width of the LSTM encoder and decoder (one layer each)."""
    prior_hidden_dim: int = 128
    """Width of the prior MLPs."""
    prior_layers: int = 4
    """Number of linear layers of each prior MLP."""
    image_features_dim: int = 128
    """Output size of the conv encoder for image observations."""
    max_len: int = 30
    """Maximum skill length (30 kitchen, 40 LIBERO); longer segments are trained on random windows."""
    beta: float = 1e-3
    """Weight of the KL term of the VAE."""
    skill_prior_smoothing: float = 0.1
    """Label smoothing of the skill prior's cross-entropy. Without it, a skill label the state determines drives the
    prior's logits apart without bound (ranges of 36 nats median on the scripted kitchen data, up to 76); the RL
    policy starts as a copy of the prior, its softmax is then saturated and its skill choice never moves (gradient
    ~ pi (1 - pi))."""
    use_progress: bool = True
    """Predict the progress l_t = t / T and stop skills on it (False: fixed-length skills, as SPiRL)."""
    autoregressive: bool = True
    """Feed the previous action to the decoder (teacher forcing in training; see ``PretrainConfig.autoregressive``)."""
    cond_dim: int = 0
    """Size of an optional conditioning vector (e.g. a language embedding) given to encoder and decoder."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form JSON-able metadata (ignored by the model)."""

    def __post_init__(self) -> None:
        for name in ("action_dim", "n_skills", "z_dim", "hidden_dim", "prior_hidden_dim", "prior_layers", "max_len"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"SkillModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.cond_dim < 0:
            raise ValueError(f"SkillModelConfig.cond_dim must be >= 0, got {self.cond_dim}")
        if not 0.0 <= self.skill_prior_smoothing < 1.0:
            raise ValueError(f"SkillModelConfig.skill_prior_smoothing must be in [0, 1), got {self.skill_prior_smoothing}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SkillModelConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"Unknown SkillModelConfig keys {unknown}; known keys are {sorted(known)}")
        return cls(**data)


def gaussian_kl(mean_p: th.Tensor, log_std_p: th.Tensor, mean_q: th.Tensor, log_std_q: th.Tensor) -> th.Tensor:
    """``KL(N(mean_p, std_p) || N(mean_q, std_q))`` summed over the last dimension."""
    var_p, var_q = (2 * log_std_p).exp(), (2 * log_std_q).exp()
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return kl.sum(dim=-1)


def gaussian_log_prob(x: th.Tensor, mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """Log density of a diagonal Gaussian, summed over the last dimension."""
    return th.distributions.Normal(mean, log_std.exp()).log_prob(x).sum(dim=-1)


class SkillPrior(nn.Module):
    """``p_d(d | s)``: logits over the K skills from an observation."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.obs_encoder = ObsEncoder(config.obs_spec, config.image_features_dim)
        self.net = mlp(self.obs_encoder.out_dim, config.n_skills, config.prior_hidden_dim, config.prior_layers)

    def forward(self, obs: TensorObs) -> th.Tensor:
        """:return: logits of shape (B, K)"""
        return self.net(self.obs_encoder(obs))


class ArgumentPrior(nn.Module):
    """``p_z(z | s, d)``: one diagonal Gaussian per skill, all K computed at once."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.n_skills, self.z_dim = config.n_skills, config.z_dim
        self.obs_encoder = ObsEncoder(config.obs_spec, config.image_features_dim)
        out_dim = 2 * config.n_skills * config.z_dim
        self.net = mlp(self.obs_encoder.out_dim, out_dim, config.prior_hidden_dim, config.prior_layers)

    def forward(self, obs: TensorObs) -> tuple[th.Tensor, th.Tensor]:
        """:return: mean and log_std, each of shape (B, K, z_dim); log_std clamped to [-5, 2]"""
        out = self.net(self.obs_encoder(obs)).view(-1, self.n_skills, 2, self.z_dim)
        mean, log_std = out[:, :, 0], out[:, :, 1]
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)


class ArgumentEncoder(nn.Module):
    """``q(z | a_1..a_T, d)``: an LSTM over the actions (plus skill one-hot and condition)."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.config = config
        in_dim = config.action_dim + config.n_skills + config.cond_dim
        self.lstm = nn.LSTM(in_dim, config.hidden_dim, batch_first=True)
        self.head = nn.Linear(config.hidden_dim, 2 * config.z_dim)

    def forward(
        self, actions: th.Tensor, mask: th.Tensor, skill: th.Tensor, cond: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        :param actions: (B, T, A) padded actions
        :param mask: (B, T) bool, True on valid steps (valid steps first)
        :param skill: (B,) long skill ids
        :param cond: (B, cond_dim) or None
        :return: mean and log_std of q, each (B, z_dim)
        """
        batch, steps, _ = actions.shape
        inputs = [actions, F.one_hot(skill, self.config.n_skills).float()[:, None].expand(batch, steps, -1)]
        if self.config.cond_dim:
            assert cond is not None, "this skill model is conditioned: pass cond"
            inputs.append(cond[:, None].expand(batch, steps, -1))
        lengths = mask.sum(dim=1).clamp(min=1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(th.cat(inputs, dim=-1), lengths, batch_first=True, enforce_sorted=False)
        _, (hidden, _) = self.lstm(packed)
        mean, log_std = self.head(hidden[-1]).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)


class SkillDecoder(nn.Module):
    """``p(a_t, l_t | z, d, a_{<t})``: an LSTM emitting actions and the predicted progress of the skill."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.config = config
        in_dim = config.z_dim + config.n_skills + config.cond_dim + (config.action_dim if config.autoregressive else 0)
        self.lstm = nn.LSTM(in_dim, config.hidden_dim, batch_first=True)
        self.action_head = nn.Linear(config.hidden_dim, config.action_dim)
        self.progress_head = nn.Linear(config.hidden_dim, 1)

    def _static_inputs(self, z: th.Tensor, skill: th.Tensor, cond: th.Tensor | None) -> th.Tensor:
        parts = [z, F.one_hot(skill, self.config.n_skills).float()]
        if self.config.cond_dim:
            assert cond is not None, "this skill model is conditioned: pass cond"
            parts.append(cond)
        return th.cat(parts, dim=-1)

    def forward(
        self, z: th.Tensor, skill: th.Tensor, actions: th.Tensor, cond: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """Teacher-forced pass over a whole (padded) sequence in one LSTM call.

        :param actions: (B, T, A) target actions (their previous step is fed when autoregressive)
        :return: predicted actions (B, T, A) and progress (B, T)
        """
        batch, steps, _ = actions.shape
        inputs = self._static_inputs(z, skill, cond)[:, None].expand(batch, steps, -1)
        if self.config.autoregressive:
            previous = th.cat([th.zeros_like(actions[:, :1]), actions[:, :-1]], dim=1)
            inputs = th.cat([inputs, previous], dim=-1)
        out, _ = self.lstm(inputs)
        return self.action_head(out), self.progress_head(out).squeeze(-1)

    @th.no_grad()
    def rollout(
        self, z: th.Tensor, skill: th.Tensor, cond: th.Tensor | None = None, steps: int | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """Open-loop decoding of a whole skill (``steps`` defaults to ``max_len``).

        :return: actions (B, steps, A) and progress (B, steps)
        """
        steps = steps or self.config.max_len
        static = self._static_inputs(z, skill, cond)[:, None]
        if not self.config.autoregressive:
            out, _ = self.lstm(static.expand(-1, steps, -1))
            return self.action_head(out), self.progress_head(out).squeeze(-1)
        # One LSTM cell step per action, written out with the LSTM's own weights: the part of the input that does
        # not change over the skill (z, d, cond) is projected once, which makes decoding ~3x cheaper than
        # calling nn.LSTM step by step.
        weight_ih, weight_hh, bias_ih, bias_hh = self.lstm.all_weights[0]
        bias = bias_ih + bias_hh
        n_static = static.shape[-1]
        w_static, w_prev = weight_ih[:, :n_static], weight_ih[:, n_static:]
        static_gates = F.linear(static[:, 0], w_static, bias)
        batch = z.shape[0]
        hidden = th.zeros(batch, self.config.hidden_dim, device=z.device)
        cell = th.zeros_like(hidden)
        previous = th.zeros(batch, self.config.action_dim, device=z.device)
        actions, hiddens = [], []
        for _ in range(steps):
            gates = static_gates + F.linear(previous, w_prev) + F.linear(hidden, weight_hh)
            in_gate, forget_gate, cell_gate, out_gate = gates.chunk(4, dim=-1)
            cell = th.sigmoid(forget_gate) * cell + th.sigmoid(in_gate) * th.tanh(cell_gate)
            hidden = th.sigmoid(out_gate) * th.tanh(cell)
            previous = self.action_head(hidden)
            actions.append(previous)
            hiddens.append(hidden)
        progress = self.progress_head(th.stack(hiddens, dim=1)).squeeze(-1)
        return th.stack(actions, dim=1), progress


class SkillModel(nn.Module):
    """Argument encoder, decoder and the two priors, with one loss function (:meth:`loss`)."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = ArgumentEncoder(config)
        self.decoder = SkillDecoder(config)
        self.skill_prior = SkillPrior(config)
        self.arg_prior = ArgumentPrior(config)

    def decode(self, z: th.Tensor, skill: th.Tensor, cond: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor]:
        """Decode whole skills at once: actions (B, max_len, A) and predicted progress (B, max_len)."""
        return self.decoder.rollout(z, skill, cond)

    def loss(self, batch: dict[str, Any]) -> dict[str, th.Tensor]:
        """Named losses of one batch, and their weighted sum under ``"total"``.

        :param batch: ``actions`` (B, T, A), ``mask`` (B, T) bool, ``progress`` (B, T) targets ``t / T_segment``,
            ``skill`` (B,) long, ``obs`` the first observation of each segment (B, ...) or dict of those,
            optionally ``cond`` (B, cond_dim)
        """
        actions, mask, skill = batch["actions"], batch["mask"].float(), batch["skill"]
        if actions.dim() != 3 or actions.shape[-1] != self.config.action_dim:
            raise ValueError(f"batch['actions'] must be (B, T, {self.config.action_dim}), got {tuple(actions.shape)}")
        if mask.shape != actions.shape[:2] or skill.shape != actions.shape[:1]:
            raise ValueError(
                f"batch shapes disagree: actions {tuple(actions.shape)}, mask {tuple(mask.shape)}, skill {tuple(skill.shape)}"
            )
        cond = batch.get("cond")
        n_valid = mask.sum().clamp(min=1.0)

        mean, log_std = self.encoder(actions, batch["mask"], skill, cond)
        z = mean + log_std.exp() * th.randn_like(mean)  # reparameterised sample
        pred_actions, pred_progress = self.decoder(z, skill, actions, cond)

        recon = (((pred_actions - actions) ** 2).sum(-1) * mask).sum() / n_valid
        if self.config.use_progress:
            progress = (((pred_progress - batch["progress"]) ** 2) * mask).sum() / n_valid
        else:
            progress = th.zeros((), device=actions.device)
        kl = gaussian_kl(mean, log_std, th.zeros_like(mean), th.zeros_like(log_std)).mean()

        skill_prior = F.cross_entropy(self.skill_prior(batch["obs"]), skill, label_smoothing=self.config.skill_prior_smoothing)
        prior_mean, prior_log_std = self.arg_prior(batch["obs"])
        rows = th.arange(skill.shape[0], device=skill.device)
        arg_prior = -gaussian_log_prob(z.detach(), prior_mean[rows, skill], prior_log_std[rows, skill]).mean()

        total = recon + progress + self.config.beta * kl + skill_prior + arg_prior
        return {
            "total": total,
            "recon": recon,
            "progress": progress,
            "kl": kl,
            "skill_prior": skill_prior,
            "arg_prior": arg_prior,
        }
