"""The skill model of EXTRACT: a beta-VAE over skill segments plus a discrete skill prior and an argument prior.

For a segment of skill ``d`` with actions ``a_1..a_T`` starting in state ``s_1``:

* argument encoder ``q(z | a_1..a_T, d)`` (LSTM), ``z`` in ``R^{z_dim}``;
* LSTM decoder ``p(a_t, l_t | z, d)`` predicting the action and the progress ``l_t = t / T`` (optionally
  autoregressive, ``p(a_t, l_t | z, d, \\hat a_{<t})``). By default it is trained **free-running**, exactly as
  :class:`~sb3_extract.wrapper.SkillEnvWrapper` runs it: each step's input is the decoder's own previous
  action (``decoder_training="free_running"``, as the authors' code); ``"teacher_forcing"`` feeds the recorded
  previous action instead (our 0.1 default, which suffers from exposure bias when the skill is executed);
* ``decoder="closed_loop"`` adds the observation of each step to the decoder's input, ``p(a_t, l_t | z, d, s_t)``
  (SPiRL's closed-loop variant): trained on the recorded states, executed one step per env step on the live ones;
* one argument space for pretraining and RL: the encoder's Gaussian lives over ``u`` and the decoder receives
  ``z = b \\tanh(u / b)`` (``arg_bound = b``, the library's ``z_max``), the same squashing the RL policy applies
  to its own Gaussian over ``u``, so the policy initialised from the argument prior is the prior in the decoder's
  ``z``-space;
* skill prior ``p_d(d | s_1)`` (categorical) and argument prior ``p_z(z | s_1, d)`` (one diagonal Gaussian per skill).

The loss (all terms masked so that padding never enters):

.. math::

    L = \\underbrace{\\|a - \\hat a\\|^2}_{recon} + \\underbrace{(l - \\hat l)^2}_{progress}
        + \\beta\\, KL(q(z|a,d) \\| N(0, I)) + \\gamma\\, KL(q(z|a,d) \\| \\mathrm{sg}[p_z(z | s_1, d)])
        - \\sum_k \\tilde y_k \\log p_d(k | s_1) - \\log p_z(\\bar z | s_1, d),
    \\qquad \\tilde y = (1 - \\epsilon)\\, \\mathrm{onehot}(d) + \\epsilon / K

where ``\\hat a`` is the decoder's output (free-running), ``\\bar z`` a stop-gradient sample of ``q`` (over ``u``
when ``arg_bound`` is set), ``\\mathrm{sg}`` a stop-gradient, ``\\gamma`` the ``prior_kl_weight`` (0 by default, the
paper's loss) and ``\\epsilon`` the skill prior's label smoothing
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
DECODER_TRAINING_MODES = ("free_running", "teacher_forcing")
DECODER_KINDS = ("open_loop", "closed_loop")
#: values of fields added after format 0.1, for library configs written before them (those were trained this way)
LEGACY_CONFIG_DEFAULTS: dict[str, Any] = {"decoder_training": "teacher_forcing", "arg_bound": None}


@dataclass(frozen=True)
class SkillArchitecture:
    """Architecture and loss weights of the skill model, the part that does not come from the data (the defaults are
    the paper's, kitchen). The one place these fields are defined: :class:`SkillModelConfig` adds the data's sizes
    to them, and :class:`~sb3_extract.offline.pretrain.PretrainConfig` nests them as ``model`` (its YAML and flags
    spell them at the top level, e.g. ``hidden_dim: 64`` / ``--hidden-dim 64``)."""

    z_dim: int = 5
    """Dimension of the continuous skill argument z."""
    hidden_dim: int = 128
    """Width of the LSTM encoder and decoder (one layer each)."""
    prior_hidden_dim: int = 128
    """Width of the prior MLPs."""
    prior_layers: int = 4
    """Number of linear layers of each prior MLP."""
    image_features_dim: int = 128
    """Output size of the priors' conv encoder for image observations."""
    max_len: int = 30
    """Maximum skill length (30 kitchen, 40 LIBERO); longer segments are trained on a random window of this length per
    epoch."""
    beta: float = 1e-3
    """Weight of the KL term of the VAE."""
    prior_kl_weight: float = 0.0
    """Weight ``gamma`` of ``KL(q(u | a, d) || sg[p_z(u | s_1, d)])``: pulls the argument encoder toward what the argument
    prior can predict from the segment's first state (the prior itself is fitted by its own term and is not moved by
    this one). The RL policy starts as the prior and explores around it, so a skill's useful arguments must be ones the
    prior puts mass on. 0 gives the paper's loss; on the kitchen, 0.01 did not change what RL reached with closed-loop
    skills (``docs/benchmarks.md``, item 9)."""
    skill_prior_smoothing: float = 0.1
    """Label smoothing eps of the skill prior's cross-entropy (targets (1 - eps) one-hot + eps / K). Without it, a
    skill label the state determines drives the prior's logits apart without bound (ranges of 36 nats median on the
    scripted kitchen data, up to 76); the RL policy starts as a copy of the prior, its softmax is then saturated and
    its skill choice never moves (gradient ~ pi (1 - pi)). eps bounds the logit range by log(1 + K (1 - eps) / eps),
    4.3 nats for K = 8. 0 gives the paper's plain cross-entropy."""
    use_progress: bool = True
    """Predict the progress l_t = t / T and stop skills on it (False: fixed-length skills, as SPiRL)."""
    autoregressive: bool = True
    """Feed the decoder's previous action back as its next input (see ``decoder_training``)."""
    start_from_previous_action: bool = False
    """Autoregressive decoders: the fed-back action of a skill's first step is the action executed just before the skill
    (the previous skill's last; zero at an episode's start) instead of zero. Without it the decoder's first action must
    come from ``z`` alone, and on the kitchen data ``z`` spends most of itself on that action: a ridge fit of the
    encoder's argument on the action before the window explains R^2 = 0.6-0.9 of it per skill (``docs/benchmarks.md``,
    item 11). Trained on the recorded action before each window (``batch["prev_action"]``)."""
    decoder_training: str = "free_running"
    """How an autoregressive decoder is trained: ``"free_running"`` (its own previous outputs are its inputs, exactly
    as it is executed; the authors' code) or ``"teacher_forcing"`` (the recorded previous actions; prone to exposure
    bias when run open loop). Irrelevant when ``autoregressive=False``."""
    decoder: str = "open_loop"
    """``"open_loop"``: the decoder sees ``(z, d)`` only and a skill's actions are planned when it starts (the paper's);
    ``"closed_loop"``: it also sees the observation at every step, ``p(a_t, l_t | z, d, s_t)`` (SPiRL's closed-loop
    variant), and runs one step per env step."""
    decoder_obs_exclude: tuple[int, ...] = ()
    """Closed loop with a vector observation: the indices of it that the decoder does not see (empty: all of it). For
    the kitchen, ``[9, ..., 17]`` hides the robot's joint velocities: under velocity control they reveal the previous
    action, which a decoder trained on recorded states can copy instead of reading ``z`` (the copycat problem of
    behaviour cloning from observation histories)."""
    decoder_obs_noise: float = 0.0
    """Closed loop with a vector observation: the standard deviation of Gaussian noise added to the observations the
    decoder sees in training (in the observation's units; never at execution, nor to the priors' inputs). A decoder
    fitted to the recorded states alone can come to rely on details of them that the states its own actions reach do
    not share; the noise asks it to act alike on nearby states (input-noise regularisation of behaviour cloning). 0:
    none. On the kitchen, 0.02 made the skills worse: they completed 48 % of the subtasks the recorded actions complete
    from the same starts instead of 70 % (``docs/benchmarks.md``, item 20)."""
    prior_obs_exclude: tuple[int, ...] = ()
    """With a vector observation: the indices of it that the two priors (and so the RL policy, which starts as a copy
    of them) do not see (empty: all of it). For the kitchen, ``[9, ..., 17]`` hides the robot's joint velocities, from
    which a prior trained on recorded states reads the skill's argument (they repeat the previous action) and which
    differ along the policy's own trajectories (``docs/benchmarks.md``, item 10)."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        for key in ("decoder_obs_exclude", "prior_obs_exclude"):
            indices = tuple(int(i) for i in getattr(self, key))  # YAML and JSON give lists
            if any(i < 0 for i in indices) or len(set(indices)) != len(indices):
                raise ValueError(f"{name}.{key} must hold distinct indices >= 0, got {list(indices)}")
            object.__setattr__(self, key, indices)
        exclude = self.decoder_obs_exclude
        if exclude and self.decoder != "closed_loop":
            raise ValueError(f"{name}.decoder_obs_exclude only applies to decoder='closed_loop' (an open-loop decoder "
                             "sees no observation); drop it or set decoder: closed_loop")
        if not 0.0 <= self.decoder_obs_noise < float("inf"):
            raise ValueError(f"{name}.decoder_obs_noise must be a finite std >= 0, got {self.decoder_obs_noise}")
        if self.decoder_obs_noise and self.decoder != "closed_loop":
            raise ValueError(f"{name}.decoder_obs_noise only applies to decoder='closed_loop' (an open-loop decoder "
                             "sees no observation); drop it or set decoder: closed_loop")
        for key in ("z_dim", "hidden_dim", "prior_hidden_dim", "prior_layers", "image_features_dim", "max_len"):
            if int(getattr(self, key)) < 1:
                raise ValueError(f"{name}.{key} must be >= 1, got {getattr(self, key)}")
        if not self.beta >= 0.0 or not self.prior_kl_weight >= 0.0:
            raise ValueError(f"{name}.beta and .prior_kl_weight must be >= 0, got {self.beta} and {self.prior_kl_weight}")
        if not 0.0 <= self.skill_prior_smoothing < 1.0:
            raise ValueError(f"{name}.skill_prior_smoothing must be in [0, 1), got {self.skill_prior_smoothing}")
        if self.decoder_training not in DECODER_TRAINING_MODES:
            raise ValueError(f"{name}.decoder_training must be one of {DECODER_TRAINING_MODES}, got {self.decoder_training!r}")
        if self.decoder not in DECODER_KINDS:
            raise ValueError(f"{name}.decoder must be one of {DECODER_KINDS}, got {self.decoder!r}")
        if self.start_from_previous_action and not self.autoregressive:
            raise ValueError(f"{name}.start_from_previous_action needs an autoregressive decoder (its first step's "
                             "fed-back action is what it sets): set autoregressive: true or drop it")


@dataclass(frozen=True, kw_only=True)
class SkillModelConfig(SkillArchitecture):
    """Everything the skill model is built from: the :class:`SkillArchitecture` fields plus the sizes that come from
    the data (action and observation, number of skills, conditioning) and the argument squashing. Saved flat in the
    library's ``library.json`` (``model_config``)."""

    action_dim: int
    """Dimension of the low-level action."""
    obs_spec: ObsSpec
    """Observation spec of the priors' input (see :mod:`sb3_extract.nets`)."""
    n_skills: int = 8
    """Number of discrete skills K (clusters)."""
    arg_bound: float | None = 2.0
    """Squash the encoder's sample ``u`` to ``z = b tanh(u / b)`` before decoding (``b`` = this value, which must equal
    the library's ``z_max``): the RL policy squashes its Gaussian the same way, so pretraining and RL share one
    argument space. ``None``: the decoder sees the raw Gaussian sample (libraries written before this option)."""
    cond_dim: int = 0
    """Size of an optional conditioning vector (e.g. a language embedding) given to encoder and decoder."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form JSON-able metadata (ignored by the model)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("action_dim", "n_skills"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"SkillModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.cond_dim < 0:
            raise ValueError(f"SkillModelConfig.cond_dim must be >= 0, got {self.cond_dim}")
        if self.arg_bound is not None and not self.arg_bound > 0:
            raise ValueError(f"SkillModelConfig.arg_bound must be > 0 or None, got {self.arg_bound}")
        if self.decoder_obs_noise and (self.obs_spec.get("type") != "vector" or len(self.obs_spec["shape"]) != 1):
            raise ValueError(f"SkillModelConfig.decoder_obs_noise needs a flat vector observation, got the spec "
                             f"{self.obs_spec}; add noise to image or dict observations in the data instead")
        for key in ("decoder_obs_exclude", "prior_obs_exclude"):
            exclude = getattr(self, key)
            if not exclude:
                continue
            if self.obs_spec.get("type") != "vector" or len(self.obs_spec["shape"]) != 1:
                raise ValueError(f"SkillModelConfig.{key} needs a flat vector observation, got the spec "
                                 f"{self.obs_spec}; hide parts of image or dict observations in the env instead")
            size = int(self.obs_spec["shape"][0])
            if max(exclude) >= size or len(exclude) >= size:
                raise ValueError(f"SkillModelConfig.{key} {list(exclude)} must be "
                                 f"indices of the {size}-d observation that leave at least one of it visible")

    @property
    def architecture(self) -> SkillArchitecture:
        """The :class:`SkillArchitecture` part of this config."""
        return SkillArchitecture(**{f.name: getattr(self, f.name) for f in dataclasses.fields(SkillArchitecture)})

    def squash(self, u: th.Tensor) -> th.Tensor:
        """``z = b tanh(u / b)`` with ``b = arg_bound`` (the identity when ``arg_bound`` is None)."""
        return u if self.arg_bound is None else self.arg_bound * th.tanh(u / self.arg_bound)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SkillModelConfig:
        """Config from saved metadata; fields written before they existed take :data:`LEGACY_CONFIG_DEFAULTS`."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"Unknown SkillModelConfig keys {unknown}; known keys are {sorted(known)}")
        return cls(**{**LEGACY_CONFIG_DEFAULTS, **data})


def gaussian_kl(mean_p: th.Tensor, log_std_p: th.Tensor, mean_q: th.Tensor, log_std_q: th.Tensor) -> th.Tensor:
    """``KL(N(mean_p, std_p) || N(mean_q, std_q))`` summed over the last dimension."""
    var_p, var_q = (2 * log_std_p).exp(), (2 * log_std_q).exp()
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return kl.sum(dim=-1)


def gaussian_log_prob(x: th.Tensor, mean: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """Log density of a diagonal Gaussian, summed over the last dimension."""
    return th.distributions.Normal(mean, log_std.exp()).log_prob(x).sum(dim=-1)


def kept_indices(config: SkillModelConfig, exclude: tuple[int, ...]) -> th.Tensor | None:
    """Indices of a flat vector observation left after ``exclude`` (``None``: keep all of it)."""
    if not exclude:
        return None
    hidden = set(exclude)
    return th.tensor([i for i in range(int(config.obs_spec["shape"][0])) if i not in hidden], dtype=th.long)


def select_kept(features: th.Tensor, keep: th.Tensor | None) -> th.Tensor:
    """``features`` less the excluded entries of its last dim (all of them when ``keep`` is ``None``)."""
    return features if keep is None else features.index_select(-1, keep)


class _PriorInput(nn.Module):
    """Base of the two priors: their observation encoder (``obs_encoder``, as in libraries written before) and the
    ``prior_obs_exclude`` entries of a vector observation left out of its features."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.obs_encoder = ObsEncoder(config.obs_spec, config.image_features_dim)
        self.obs_keep: th.Tensor | None
        # derived from the config: not in the state dict, so the weights' names stay those of libraries written before
        self.register_buffer("obs_keep", kept_indices(config, config.prior_obs_exclude), persistent=False)
        self.n_features = int(self.obs_encoder.out_dim) if self.obs_keep is None else len(self.obs_keep)

    def features(self, obs: TensorObs) -> th.Tensor:
        return select_kept(self.obs_encoder(obs), self.obs_keep)


class SkillPrior(_PriorInput):
    """``p_d(d | s)``: logits over the K skills from an observation."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__(config)
        self.net = mlp(self.n_features, config.n_skills, config.prior_hidden_dim, config.prior_layers)

    def forward(self, obs: TensorObs) -> th.Tensor:
        """:return: logits of shape (B, K)"""
        return self.net(self.features(obs))


class ArgumentPrior(_PriorInput):
    """``p_z(z | s, d)``: one diagonal Gaussian per skill, all K computed at once."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__(config)
        self.n_skills, self.z_dim = config.n_skills, config.z_dim
        out_dim = 2 * config.n_skills * config.z_dim
        self.net = mlp(self.n_features, out_dim, config.prior_hidden_dim, config.prior_layers)

    def forward(self, obs: TensorObs) -> tuple[th.Tensor, th.Tensor]:
        """:return: mean and log_std, each of shape (B, K, z_dim); log_std clamped to [-5, 2]"""
        out = self.net(self.features(obs)).view(-1, self.n_skills, 2, self.z_dim)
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
        # The LSTM is causal and valid steps come first, so its output at step length - 1 is the hidden state after
        # the last valid action: exactly what a packed sequence gives, without the packed backward pass, which
        # zero-fills the whole packed batch once per time step (~5x slower training on CPU).
        out, _ = self.lstm(th.cat(inputs, dim=-1))
        last = (mask.sum(dim=1).clamp(min=1) - 1).to(out.device)
        hidden = out[th.arange(batch, device=out.device), last]
        mean, log_std = self.head(hidden).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)


@dataclass
class DecoderState:
    """Skills being executed one step at a time (:meth:`SkillDecoder.begin` / :meth:`SkillDecoder.advance`)."""

    first_gates: th.Tensor
    """(B, 4H) gates of step 0 from the inputs fixed over the skill (z, d, cond)."""
    later_gates: th.Tensor
    """(B, 4H) the same plus the fed-back action's bias (autoregressive decoders), for steps t > 0."""
    recurrent: th.Tensor
    """(4H, H) recurrent weights, with the fed-back action folded in (autoregressive decoders)."""
    hidden: th.Tensor
    cell: th.Tensor
    step: int = 0
    obs_weight: th.Tensor | None = None
    """(4H, F) closed loop: the gates' weights of the step's observation features (:meth:`SkillDecoder.begin` only)."""
    head_weight: th.Tensor | None = None
    """(A + 1, H) the action and progress heads in one matrix (:meth:`SkillDecoder.begin` only), with ``head_bias``."""
    head_bias: th.Tensor | None = None


class SkillDecoder(nn.Module):
    """``p(a_t, l_t | z, d, a_{<t})`` (open loop) or ``p(a_t, l_t | z, d, s_t, a_{<t})`` (``decoder="closed_loop"``):
    an LSTM emitting actions and the predicted progress of the skill.

    Its input at step ``t`` is ``[z, onehot(d), cond, f(s_t), a_{t-1}]``: ``f`` is an observation encoder of the
    library's observation spec (closed loop only; the priors' kind of encoder, its own weights) and ``a_{t-1}`` the
    decoder's previous action (autoregressive only). At ``t = 0`` that is zero, or with ``start_from_previous_action``
    the action executed just before the skill (``prev_action`` of :meth:`forward`, :meth:`begin` and :meth:`rollout`,
    which other decoders ignore).
    """

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.config = config
        self.closed_loop = config.decoder == "closed_loop"
        self.obs_encoder = ObsEncoder(config.obs_spec, config.image_features_dim) if self.closed_loop else None
        self.obs_keep: th.Tensor | None
        # derived from the config: not in the state dict
        self.register_buffer("obs_keep", kept_indices(config, config.decoder_obs_exclude), persistent=False)
        self.n_static = config.z_dim + config.n_skills + config.cond_dim
        self.n_obs = 0
        if self.obs_encoder is not None:
            self.n_obs = int(self.obs_encoder.out_dim) if self.obs_keep is None else len(self.obs_keep)
        in_dim = self.n_static + self.n_obs + (config.action_dim if config.autoregressive else 0)
        self.lstm = nn.LSTM(in_dim, config.hidden_dim, batch_first=True)
        self.action_head = nn.Linear(config.hidden_dim, config.action_dim)
        self.progress_head = nn.Linear(config.hidden_dim, 1)

    def _static_inputs(self, z: th.Tensor, skill: th.Tensor, cond: th.Tensor | None) -> th.Tensor:
        parts = [z, F.one_hot(skill, self.config.n_skills).float()]
        if self.config.cond_dim:
            assert cond is not None, "this skill model is conditioned: pass cond"
            parts.append(cond)
        return th.cat(parts, dim=-1)

    def step_features(self, step_obs: TensorObs) -> th.Tensor:
        """``f(s_t)`` for observations with two leading dims (B, T, ...) (or a dict of those): (B, T, F)."""
        assert self.obs_encoder is not None
        first = step_obs if isinstance(step_obs, th.Tensor) else next(iter(step_obs.values()))
        batch, steps = first.shape[:2]
        flat = {k: v.flatten(0, 1) for k, v in step_obs.items()} if isinstance(step_obs, dict) else step_obs.flatten(0, 1)
        return self._encode_obs(flat).view(batch, steps, -1)

    def _encode_obs(self, obs: TensorObs) -> th.Tensor:
        """``f(s)`` of observations with one leading dim, less the ``decoder_obs_exclude`` entries."""
        assert self.obs_encoder is not None
        return select_kept(self.obs_encoder(obs), self.obs_keep)

    def forward(
        self,
        z: th.Tensor,
        skill: th.Tensor,
        steps: int,
        cond: th.Tensor | None = None,
        teacher_actions: th.Tensor | None = None,
        step_obs: TensorObs | None = None,
        prev_action: th.Tensor | None = None,
    ) -> tuple[th.Tensor, th.Tensor]:
        """Decode ``steps`` actions of each skill, differentiably.

        Free-running (``teacher_actions=None``): each step of an autoregressive decoder gets its own previous output,
        exactly as :meth:`rollout` and :meth:`advance` execute it. With ``teacher_actions`` (B, steps, A) it gets the
        recorded previous action instead (teacher forcing), in one LSTM call.

        :param step_obs: closed loop only: the observation at every step, (B, steps, ...) or a dict of those
        :param prev_action: (B, A) the action executed before each skill (``start_from_previous_action`` only)
        :return: predicted actions (B, steps, A) and progress (B, steps)
        """
        static = self._static_inputs(z, skill, cond)
        first_fed_back = self._first_fed_back(prev_action, z)
        features = None
        if self.closed_loop:
            if step_obs is None:
                raise ValueError("A closed-loop decoder needs the observation of every step: pass step_obs")
            features = self.step_features(step_obs)
            if features.shape[1] != steps:
                raise ValueError(f"step_obs must have {steps} steps, got {features.shape[1]}")
        if teacher_actions is not None and teacher_actions.shape[1] != steps:
            raise ValueError(f"teacher_actions must have {steps} steps, got shape {tuple(teacher_actions.shape)}")
        if not self.config.autoregressive or teacher_actions is not None:
            # nothing is fed back (or the recorded actions are): one LSTM call over the whole sequence
            parts = [static[:, None].expand(-1, steps, -1)]
            if features is not None:
                parts.append(features)
            if self.config.autoregressive and teacher_actions is not None:
                first = th.zeros_like(teacher_actions[:, 0]) if first_fed_back is None else first_fed_back
                parts.append(th.cat([first[:, None], teacher_actions[:, :-1]], dim=1))
            out, _ = self.lstm(th.cat(parts, dim=-1))
            return self.action_head(out), self.progress_head(out).squeeze(-1)
        state = self._begin(static, first_fed_back)
        # unbind, not indexing per step: the backward of t indexings would zero-fill the whole (B, T, 4H) gates T times
        obs_gates = [None] * steps if features is None else F.linear(features, self._obs_weights()).unbind(1)
        hiddens = [self._advance(state, obs_gates[t]) for t in range(steps)]
        stacked = th.stack(hiddens, dim=1)
        return self.action_head(stacked), self.progress_head(stacked).squeeze(-1)

    # The LSTM cell written out with its own weights. The input that does not change over the skill (z, d, cond) is
    # projected once, and the fed-back action a_{t-1} = W_a h_{t-1} + b_a is folded into the recurrent weights:
    # W_prev a_{t-1} + W_hh h_{t-1} = (W_hh + W_prev W_a) h_{t-1} + W_prev b_a. Each step is then one matrix product
    # (plus the observation's for closed loop), and all actions come from the stacked hidden states at the end (~2x
    # faster to train). Training, open-loop rollouts and step-by-step execution all run this code.
    def _obs_weights(self) -> th.Tensor:
        weight_ih = self.lstm.all_weights[0][0]
        return weight_ih[:, self.n_static : self.n_static + self.n_obs]

    def _first_fed_back(self, prev_action: th.Tensor | None, z: th.Tensor) -> th.Tensor | None:
        """The fed-back action of step 0 when it is not zero: the action before the skill (zero where not given)."""
        if not self.config.start_from_previous_action:
            return None
        if prev_action is None:
            return z.new_zeros(z.shape[0], self.config.action_dim)
        if prev_action.shape != (z.shape[0], self.config.action_dim):
            raise ValueError(f"prev_action must be (B, {self.config.action_dim}) = ({z.shape[0]}, "
                             f"{self.config.action_dim}), got {tuple(prev_action.shape)}")
        return prev_action.to(z.dtype)

    def _begin(self, static: th.Tensor, first_fed_back: th.Tensor | None = None) -> DecoderState:
        weight_ih, weight_hh, bias_ih, bias_hh = self.lstm.all_weights[0]
        gates = F.linear(static, weight_ih[:, : self.n_static], bias_ih + bias_hh)
        first_gates: th.Tensor = gates
        later_gates: th.Tensor = gates
        recurrent: th.Tensor = weight_hh
        if self.config.autoregressive:
            w_prev = weight_ih[:, self.n_static + self.n_obs :]
            recurrent = weight_hh + w_prev @ self.action_head.weight
            later_gates = gates + w_prev @ self.action_head.bias
            if first_fed_back is not None:
                first_gates = gates + F.linear(first_fed_back, w_prev)
        hidden = static.new_zeros(static.shape[0], self.config.hidden_dim)
        return DecoderState(first_gates, later_gates, recurrent, hidden, th.zeros_like(hidden))

    def _advance(self, state: DecoderState, obs_gates: th.Tensor | None) -> th.Tensor:
        """One cell step in place; returns the new hidden state (B, H)."""
        # the first step's hidden state is zero, and so its fed-back action unless first_gates holds one
        gates = state.first_gates if state.step == 0 else state.later_gates + F.linear(state.hidden, state.recurrent)
        if obs_gates is not None:
            gates = gates + obs_gates
        in_gate, forget_gate, cell_gate, out_gate = gates.chunk(4, dim=-1)
        state.cell = th.sigmoid(forget_gate) * state.cell + th.sigmoid(in_gate) * th.tanh(cell_gate)
        state.hidden = th.sigmoid(out_gate) * th.tanh(state.cell)
        state.step += 1
        return state.hidden

    # Execution runs one step per env step, where a closed-loop decoder's torch calls are most of its cost: begin()
    # prepares what every step reuses (the observation's gate weights as one contiguous matrix, both heads in one), and
    # both run in inference mode.
    @th.inference_mode()
    def begin(
        self, z: th.Tensor, skill: th.Tensor, cond: th.Tensor | None = None, prev_action: th.Tensor | None = None
    ) -> DecoderState:
        """Start executing skills ``(d, z)`` one step at a time (closed loop: each step sees the current state).

        :param prev_action: (B, A) the action executed just before (used with ``start_from_previous_action``)
        """
        state = self._begin(self._static_inputs(z, skill, cond), self._first_fed_back(prev_action, z))
        if self.obs_encoder is not None:
            state.obs_weight = self._obs_weights().contiguous()  # a column slice: F.linear would copy it every step
        state.head_weight = th.cat([self.action_head.weight, self.progress_head.weight])
        state.head_bias = th.cat([self.action_head.bias, self.progress_head.bias])
        return state

    @th.inference_mode()
    def advance(self, state: DecoderState, obs: TensorObs | None = None) -> tuple[th.Tensor, th.Tensor]:
        """The next action (B, A) and predicted progress (B,) of skills begun with :meth:`begin`.

        :param obs: closed loop only: the current observation (B, ...) or a dict of those
        """
        if state.head_weight is None:
            raise ValueError("advance() continues a state made by begin()")
        obs_gates = None
        if self.obs_encoder is not None:
            if obs is None:
                raise ValueError("A closed-loop decoder needs the current observation at every step")
            obs_gates = F.linear(self._encode_obs(obs), state.obs_weight)
        out = F.linear(self._advance(state, obs_gates), state.head_weight, state.head_bias)
        return out[:, :-1], out[:, -1]

    @th.no_grad()
    def rollout(
        self, z: th.Tensor, skill: th.Tensor, cond: th.Tensor | None = None, steps: int | None = None,
        prev_action: th.Tensor | None = None,
    ) -> tuple[th.Tensor, th.Tensor]:
        """Open-loop decoding of whole skills as they are executed (``steps`` defaults to ``max_len``; ``prev_action``
        as in :meth:`begin`).

        :return: actions (B, steps, A) and progress (B, steps)
        """
        if self.closed_loop:
            raise ValueError("A closed-loop decoder cannot plan a skill ahead: execute it with begin() / advance()")
        return self(z, skill, steps or self.config.max_len, cond, prev_action=prev_action)


class SkillModel(nn.Module):
    """Argument encoder, decoder and the two priors, with one loss function (:meth:`loss`)."""

    def __init__(self, config: SkillModelConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = ArgumentEncoder(config)
        self.decoder = SkillDecoder(config)
        self.skill_prior = SkillPrior(config)
        self.arg_prior = ArgumentPrior(config)

    def decode(
        self, z: th.Tensor, skill: th.Tensor, cond: th.Tensor | None = None, prev_action: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """Decode whole skills at once: actions (B, max_len, A) and predicted progress (B, max_len)."""
        return self.decoder.rollout(z, skill, cond, prev_action=prev_action)

    @th.no_grad()
    def encode(
        self, actions: th.Tensor, mask: th.Tensor, skill: th.Tensor, cond: th.Tensor | None = None
    ) -> th.Tensor:
        """The argument of recorded action windows in the decoder's (and the RL policy's) space: ``squash(mean_q)``.

        Shapes as in :meth:`ArgumentEncoder.forward`; returns (B, z_dim).
        """
        mean, _ = self.encoder(actions, mask, skill, cond)
        return self.config.squash(mean)

    @th.no_grad()
    def rollout_error(self, batch: dict[str, Any]) -> th.Tensor:
        """Open-loop reconstruction error as the skills are executed: ``||a - rollout(encode(a))||^2`` per valid step.

        The argument is the encoder's mean (no sampling) and the decoder runs free, whatever ``decoder_training``
        is, so this measures what :class:`~sb3_extract.wrapper.SkillEnvWrapper` would execute. Batch as in
        :meth:`loss`; returns a scalar.
        """
        actions, mask, skill = batch["actions"], batch["mask"], batch["skill"]
        cond = batch.get("cond")
        z = self.encode(actions, mask, skill, cond)
        predicted, _ = self.decoder(z, skill, actions.shape[1], cond, step_obs=batch.get("step_obs"),
                                    prev_action=batch.get("prev_action"))
        weights = mask.float()
        return (((predicted - actions) ** 2).sum(-1) * weights).sum() / weights.sum().clamp(min=1.0)

    def loss(self, batch: dict[str, Any]) -> dict[str, th.Tensor]:
        """Named losses of one batch, and their weighted sum under ``"total"``.

        :param batch: ``actions`` (B, T, A), ``mask`` (B, T) bool, ``progress`` (B, T) targets ``t / T_segment``,
            ``skill`` (B,) long, ``obs`` the first observation of each segment (B, ...) or dict of those,
            optionally ``cond`` (B, cond_dim); closed-loop decoders also need ``step_obs``, the observation of
            every step (B, T, ...) or a dict of those; ``start_from_previous_action`` reads ``prev_action`` (B, A),
            the recorded action before each window (zero at a trajectory's start)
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
        u = mean + log_std.exp() * th.randn_like(mean)  # reparameterised sample
        teacher = actions if self.config.decoder_training == "teacher_forcing" else None
        z = self.config.squash(u)
        step_obs = batch.get("step_obs")
        if self.training and self.config.decoder_obs_noise and step_obs is not None:
            step_obs = step_obs + self.config.decoder_obs_noise * th.randn_like(step_obs)
        pred_actions, pred_progress = self.decoder(z, skill, actions.shape[1], cond, teacher, step_obs,
                                                   batch.get("prev_action"))

        recon = (((pred_actions - actions) ** 2).sum(-1) * mask).sum() / n_valid
        if self.config.use_progress:
            progress = (((pred_progress - batch["progress"]) ** 2) * mask).sum() / n_valid
        else:
            progress = th.zeros((), device=actions.device)
        kl = gaussian_kl(mean, log_std, th.zeros_like(mean), th.zeros_like(log_std)).mean()

        skill_prior = F.cross_entropy(self.skill_prior(batch["obs"]), skill, label_smoothing=self.config.skill_prior_smoothing)
        prior_mean, prior_log_std = self.arg_prior(batch["obs"])
        rows = th.arange(skill.shape[0], device=skill.device)
        # the prior models u, as the RL policy's Gaussian does (both are squashed the same way)
        prior_mean, prior_log_std = prior_mean[rows, skill], prior_log_std[rows, skill]
        arg_prior = -gaussian_log_prob(u.detach(), prior_mean, prior_log_std).mean()
        # how far the posterior is from what the prior predicts; logged always, trained on when prior_kl_weight > 0
        kl_prior = gaussian_kl(mean, log_std, prior_mean.detach(), prior_log_std.detach()).mean()

        total = recon + progress + self.config.beta * kl + skill_prior + arg_prior
        if self.config.prior_kl_weight > 0.0:
            total = total + self.config.prior_kl_weight * kl_prior
        return {
            "total": total,
            "recon": recon,
            "progress": progress,
            "kl": kl,
            "kl_prior": kl_prior,
            "skill_prior": skill_prior,
            "arg_prior": arg_prior,
        }
