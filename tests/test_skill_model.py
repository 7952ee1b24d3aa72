import json

import pytest
import torch as th

from sb3_extract.skill_model import SkillModel, SkillModelConfig, gaussian_kl

SPEC = {"type": "vector", "shape": [4]}


def make_model(**kwargs) -> SkillModel:
    th.manual_seed(0)
    config = SkillModelConfig(action_dim=2, obs_spec=SPEC, n_skills=3, z_dim=2, hidden_dim=16, prior_hidden_dim=16,
                              prior_layers=2, max_len=6, **kwargs)
    return SkillModel(config)


def make_batch(lengths=(6, 3, 1)):
    batch_size, steps = len(lengths), 6
    mask = th.zeros(batch_size, steps, dtype=th.bool)
    for i, length in enumerate(lengths):
        mask[i, :length] = True
    progress = th.stack([th.arange(1, steps + 1) / max(length, 1) for length in lengths]).float()
    return {"actions": th.randn(batch_size, steps, 2), "mask": mask, "progress": progress,
            "skill": th.tensor([0, 1, 2]), "obs": th.randn(batch_size, 4)}


@pytest.mark.parametrize("autoregressive", [True, False])
def test_padding_never_enters_the_loss(autoregressive):
    model = make_model(autoregressive=autoregressive)
    batch = make_batch()
    th.manual_seed(1)
    losses = model.loss(batch)
    padded = dict(batch)
    padded["actions"] = batch["actions"].clone()
    padded["actions"][~batch["mask"]] = 1e3  # garbage in the padding
    padded["progress"] = batch["progress"].clone()
    padded["progress"][~batch["mask"]] = -7.0
    th.manual_seed(1)
    losses_padded = model.loss(padded)
    for key in losses:
        assert th.allclose(losses[key], losses_padded[key]), key
    assert set(losses) == {"total", "recon", "progress", "kl", "kl_prior", "skill_prior", "arg_prior"}


def test_loss_is_weighted_sum_and_trains():
    model = make_model()
    batch = make_batch()
    optimizer = th.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(300):  # free-running (the default) needs more steps than teacher forcing to fit noise
        losses = model.loss(batch)
        expected = losses["recon"] + losses["progress"] + 1e-3 * losses["kl"] + losses["skill_prior"] + losses["arg_prior"]
        assert th.allclose(losses["total"], expected)
        optimizer.zero_grad()
        losses["total"].backward()
        optimizer.step()
        first = first if first is not None else losses["recon"].item()
    assert losses["recon"].item() < 0.5 * first
    assert losses["skill_prior"].item() < 0.5  # 3 observations, 3 skills: the prior can memorise them


def test_arg_prior_gets_no_gradient_into_the_encoder():
    model = make_model()
    losses = model.loss(make_batch())
    losses["arg_prior"].backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in model.encoder.parameters())


def test_prior_kl_weight_pulls_the_encoder_toward_the_prior_and_leaves_the_prior_alone():
    batch = make_batch()
    plain, pulled = make_model(), make_model(prior_kl_weight=0.5)  # same seed: same weights
    th.manual_seed(1)
    plain_losses = plain.loss(batch)
    th.manual_seed(1)
    losses = pulled.loss(batch)
    assert th.allclose(losses["total"], plain_losses["total"] + 0.5 * plain_losses["kl_prior"])
    mean, log_std = pulled.encoder(batch["actions"], batch["mask"], batch["skill"])
    prior_mean, prior_log_std = pulled.arg_prior(batch["obs"])
    rows = th.arange(3)
    expected = gaussian_kl(mean, log_std, prior_mean[rows, batch["skill"]], prior_log_std[rows, batch["skill"]]).mean()
    assert th.allclose(losses["kl_prior"], expected)
    losses["kl_prior"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in pulled.encoder.parameters())
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in pulled.arg_prior.parameters())
    # trained on it, the posterior moves toward the (fixed) prior
    optimizer = th.optim.Adam(pulled.encoder.parameters(), lr=1e-2)
    first = losses["kl_prior"].item()
    for _ in range(50):
        optimizer.zero_grad()
        pulled.loss(batch)["kl_prior"].backward()
        optimizer.step()
    assert pulled.loss(batch)["kl_prior"].item() < 0.5 * first
    with pytest.raises(ValueError, match="prior_kl_weight"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, prior_kl_weight=-1.0)


@pytest.mark.parametrize("autoregressive", [True, False])
def test_rollout_matches_teacher_forcing_on_its_own_actions(autoregressive):
    model = make_model(autoregressive=autoregressive)
    z, skill = th.randn(2, 2), th.tensor([0, 2])
    actions, progress = model.decode(z, skill)
    assert actions.shape == (2, 6, 2) and progress.shape == (2, 6)
    forced_actions, forced_progress = model.decoder(z, skill, 6, teacher_actions=actions)
    assert th.allclose(actions, forced_actions, atol=1e-5)
    assert th.allclose(progress, forced_progress, atol=1e-5)


def test_free_running_training_pass_is_the_executed_rollout():
    # the differentiable pass the loss uses (default: free-running) gives exactly what rollout() executes
    model = make_model()
    assert model.config.decoder_training == "free_running"
    z, skill = th.randn(3, 2), th.tensor([0, 1, 2])
    trained_actions, trained_progress = model.decoder(z, skill, 6)
    assert trained_actions.requires_grad
    executed_actions, executed_progress = model.decode(z, skill)
    assert (trained_actions - executed_actions).abs().max() < 1e-6
    assert (trained_progress - executed_progress).abs().max() < 1e-6


@pytest.mark.parametrize("mode", ["free_running", "teacher_forcing"])
def test_decoder_training_mode_decides_what_the_decoder_sees(mode):
    # free-running: the recorded actions reach the decoder only through z; teacher forcing: as its inputs too
    model = make_model(decoder_training=mode)
    batch = make_batch()
    th.manual_seed(3)
    base = model.loss(batch)["recon"]
    # the encoder sees a changed action in both modes: freeze it to its (noise-free) output on the original actions
    mean, _ = model.encoder(batch["actions"], batch["mask"], batch["skill"])
    model.encoder.forward = lambda *args, **kwargs: (mean, th.full_like(mean, -40.0))  # type: ignore[method-assign]
    changed = dict(batch)
    changed["actions"] = batch["actions"].clone()
    changed["actions"][0, 2] += 5.0  # a middle step of the 6-step window
    th.manual_seed(3)
    forced_inputs = model.decoder(model.config.squash(mean), batch["skill"], 6, teacher_actions=changed["actions"])[0]
    free_inputs = model.decoder(model.config.squash(mean), batch["skill"], 6)[0]
    th.manual_seed(3)
    recon = model.loss(changed)["recon"]
    assert not th.allclose(recon, base)  # the target moved in both modes
    expected = forced_inputs if mode == "teacher_forcing" else free_inputs
    residual = ((expected - changed["actions"]) ** 2).sum(-1) * batch["mask"]
    assert th.allclose(recon, residual.sum() / batch["mask"].sum())


def test_arguments_are_squashed_into_the_policy_space():
    model = make_model()
    assert model.config.arg_bound == 2.0
    u = th.tensor([[-50.0, 0.0], [0.3, 50.0]])
    z = model.config.squash(u)
    assert (z.abs() <= 2.0).all() and th.allclose(z[0, 1], th.tensor(0.0))
    assert th.allclose(z, 2.0 * th.tanh(u / 2.0))
    # the encoder's argument of a window lies in the squashed space
    batch = make_batch()
    encoded = model.encode(batch["actions"], batch["mask"], batch["skill"])
    mean, _ = model.encoder(batch["actions"], batch["mask"], batch["skill"])
    assert th.allclose(encoded, 2.0 * th.tanh(mean / 2.0))
    raw = make_model(arg_bound=None)
    assert th.equal(raw.config.squash(u), u)


def test_rollout_error_is_the_open_loop_error_of_the_encoded_argument():
    model = make_model(decoder_training="teacher_forcing")
    batch = make_batch()
    z = model.encode(batch["actions"], batch["mask"], batch["skill"])
    actions, _ = model.decode(z, batch["skill"])
    expected = (((actions - batch["actions"]) ** 2).sum(-1) * batch["mask"]).sum() / batch["mask"].sum()
    assert th.allclose(model.rollout_error(batch), expected)


def test_legacy_configs_load_as_they_were_trained():
    # library.json written before decoder_training / arg_bound existed: teacher-forced, unsquashed
    legacy = SkillModelConfig.from_dict({"action_dim": 2, "obs_spec": SPEC})
    assert legacy.decoder_training == "teacher_forcing" and legacy.arg_bound is None
    fresh = SkillModelConfig(action_dim=2, obs_spec=SPEC)
    assert fresh.decoder_training == "free_running" and fresh.arg_bound == 2.0
    assert SkillModelConfig.from_dict(fresh.to_dict()) == fresh
    with pytest.raises(ValueError, match="decoder_training"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder_training="scheduled")
    with pytest.raises(ValueError, match="arg_bound"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, arg_bound=0.0)


def test_gaussian_kl_hand_computed():
    # KL(N(1, 1) || N(0, 1)) = 0.5 per dim; summed over 2 dims
    kl = gaussian_kl(th.ones(1, 2), th.zeros(1, 2), th.zeros(1, 2), th.zeros(1, 2))
    assert th.allclose(kl, th.tensor([1.0]))


def test_config_validation():
    with pytest.raises(ValueError, match="n_skills"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, n_skills=0)
    with pytest.raises(ValueError, match="Unknown"):
        SkillModelConfig.from_dict({"action_dim": 2, "obs_spec": SPEC, "zdim": 3})
    with pytest.raises(ValueError, match="actions"):
        make_model().loss({**make_batch(), "actions": th.zeros(3, 6, 5)})


@pytest.mark.parametrize("smoothing", [0.0, 0.1])
def test_skill_prior_smoothing_bounds_the_prior_logits(smoothing):
    # the skill is a function of the state (as on scripted data): plain cross-entropy drives the prior's probability
    # of the labelled skill to 1, label smoothing eps stops it at 1 - eps + eps / K
    model = make_model(skill_prior_smoothing=smoothing)
    obs, skill = th.randn(3, 4), th.tensor([0, 1, 2])
    optimizer = th.optim.Adam(model.skill_prior.parameters(), lr=1e-2)
    for _ in range(400):
        loss = model.loss({**make_batch(), "obs": obs, "skill": skill})["skill_prior"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    top = th.softmax(model.skill_prior(obs), dim=-1)[th.arange(3), skill]
    if smoothing:
        assert th.allclose(top, th.full((3,), 1 - smoothing + smoothing / 3), atol=0.01)
    else:
        assert (top > 0.995).all()  # and still rising


def test_skill_prior_smoothing_validation():
    with pytest.raises(ValueError, match="skill_prior_smoothing"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, skill_prior_smoothing=1.0)


@pytest.mark.parametrize("autoregressive", [True, False])
def test_closed_loop_step_by_step_equals_the_training_pass(autoregressive):
    model = make_model(decoder="closed_loop", autoregressive=autoregressive)
    z, skill = th.randn(3, 2), th.tensor([0, 1, 2])
    states = th.randn(3, 6, 4)  # recorded observations of each step
    trained, trained_progress = model.decoder(z, skill, 6, step_obs=states)
    state = model.decoder.begin(z, skill)
    for t in range(6):
        action, progress = model.decoder.advance(state, states[:, t])
        assert (action - trained[:, t]).abs().max() < 1e-5
        assert (progress - trained_progress[:, t]).abs().max() < 1e-5
    # the states matter: other states, other actions
    other, _ = model.decoder(z, skill, 6, step_obs=states + 1.0)
    assert not th.allclose(other, trained)


def test_closed_loop_decoder_needs_the_states():
    model = make_model(decoder="closed_loop")
    batch = make_batch()
    with pytest.raises(ValueError, match="step_obs"):
        model.loss(batch)
    with pytest.raises(ValueError, match="closed-loop"):
        model.decode(th.zeros(1, 2), th.tensor([0]))
    losses = model.loss({**batch, "step_obs": th.randn(3, 6, 4)})
    assert th.isfinite(losses["total"])
    forced = make_model(decoder="closed_loop", decoder_training="teacher_forcing")
    assert th.isfinite(forced.loss({**batch, "step_obs": th.randn(3, 6, 4)})["total"])
    with pytest.raises(ValueError, match="decoder"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder="feedback")


def test_open_loop_step_by_step_equals_the_rollout():
    model = make_model()
    z, skill = th.randn(2, 2), th.tensor([1, 2])
    actions, progress = model.decode(z, skill)
    state = model.decoder.begin(z, skill)
    for t in range(6):
        action, step_progress = model.decoder.advance(state)
        assert th.allclose(action, actions[:, t], atol=1e-6) and th.allclose(step_progress, progress[:, t], atol=1e-6)


@pytest.mark.parametrize("autoregressive", [True, False])
def test_closed_loop_decoder_does_not_see_the_excluded_observation(autoregressive):
    model = make_model(decoder="closed_loop", autoregressive=autoregressive, decoder_obs_exclude=[1, 3])
    z, skill = th.randn(3, 2), th.tensor([0, 1, 2])
    states = th.randn(3, 6, 4)
    trained, _ = model.decoder(z, skill, 6, step_obs=states)
    hidden_changed, visible_changed = states.clone(), states.clone()
    hidden_changed[..., [1, 3]] += 5.0
    visible_changed[..., 0] += 5.0
    assert th.equal(model.decoder(z, skill, 6, step_obs=hidden_changed)[0], trained)
    assert not th.allclose(model.decoder(z, skill, 6, step_obs=visible_changed)[0], trained)
    # executed step by step on the full observation: the same actions as the training pass
    state = model.decoder.begin(z, skill)
    for t in range(6):
        action, _ = model.decoder.advance(state, hidden_changed[:, t])
        assert (action - trained[:, t]).abs().max() < 1e-5
    assert model.decoder.lstm.input_size == 2 + 3 + 2 + (2 if autoregressive else 0)  # z, onehot(d), 2 of 4 obs, a


def test_decoder_obs_exclude_validation_and_round_trip():
    config = SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder="closed_loop", decoder_obs_exclude=[3, 1])
    assert config.decoder_obs_exclude == (3, 1)
    assert SkillModelConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="closed_loop"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder_obs_exclude=[1])
    with pytest.raises(ValueError, match="4-d observation"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder="closed_loop", decoder_obs_exclude=[4])
    with pytest.raises(ValueError, match="distinct"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder="closed_loop", decoder_obs_exclude=[1, 1])
    with pytest.raises(ValueError, match="flat vector"):
        SkillModelConfig(action_dim=2, obs_spec={"type": "image", "shape": [3, 8, 8]}, decoder="closed_loop",
                         decoder_obs_exclude=[0])


def test_decoder_obs_noise_perturbs_only_the_decoders_training_inputs():
    noisy, clean = make_model(decoder="closed_loop", decoder_obs_noise=0.5), make_model(decoder="closed_loop")
    assert set(noisy.state_dict()) == set(clean.state_dict())  # same weights: the noise is training-only
    noisy.load_state_dict(clean.state_dict())
    batch = {**make_batch(), "step_obs": th.randn(3, 6, 4)}

    def losses(model):
        th.manual_seed(1)  # the same encoder sample for both models
        return model.loss(batch)

    trained_noisy, trained_clean = losses(noisy), losses(clean)
    assert not th.allclose(trained_noisy["recon"], trained_clean["recon"])  # the decoder saw other states
    for key in ("skill_prior", "arg_prior", "kl"):  # the priors and the encoder did not
        assert th.equal(trained_noisy[key], trained_clean[key])
    noisy.eval()
    clean.eval()
    assert th.equal(losses(noisy)["recon"], losses(clean)["recon"])  # evaluation: no noise
    z, skill = th.randn(3, 2), th.tensor([0, 1, 2])
    assert th.equal(noisy.decoder(z, skill, 6, step_obs=batch["step_obs"])[0],
                    clean.decoder(z, skill, 6, step_obs=batch["step_obs"])[0])  # execution: no noise


def test_decoder_obs_noise_validation_and_round_trip():
    config = SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder="closed_loop", decoder_obs_noise=0.02)
    assert SkillModelConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="closed_loop"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder_obs_noise=0.02)
    for bad in (-0.1, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="finite std"):
            SkillModelConfig(action_dim=2, obs_spec=SPEC, decoder="closed_loop", decoder_obs_noise=bad)
    with pytest.raises(ValueError, match="flat vector"):
        SkillModelConfig(action_dim=2, obs_spec={"type": "image", "shape": [3, 8, 8]}, decoder="closed_loop",
                         decoder_obs_noise=0.02)


def test_priors_do_not_see_the_excluded_observation_and_keep_their_weight_names():
    model = make_model(prior_obs_exclude=[1, 3])
    assert set(model.state_dict()) == set(make_model().state_dict())  # same names: old libraries still load
    obs = th.randn(5, 4)
    changed = obs.clone()
    changed[:, [1, 3]] += 10.0  # hidden entries
    with th.no_grad():
        assert th.equal(model.skill_prior(obs), model.skill_prior(changed))
        assert all(th.equal(a, b) for a, b in zip(model.arg_prior(obs), model.arg_prior(changed), strict=True))
        visible = obs.clone()
        visible[:, 0] += 10.0
        assert not th.allclose(model.skill_prior(obs), model.skill_prior(visible))
        assert not th.allclose(model.arg_prior(obs)[0], model.arg_prior(visible)[0])
    assert model.skill_prior.net[0].in_features == 2
    # the RL policy's copy of the priors hides the same entries
    import copy

    actor = copy.deepcopy(model.arg_prior)
    with th.no_grad():
        assert th.equal(actor(obs)[0], actor(changed)[0])
    config = model.config
    assert SkillModelConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="prior_obs_exclude .*4-d observation"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, prior_obs_exclude=[0, 1, 2, 3])
    with pytest.raises(ValueError, match="prior_obs_exclude must hold distinct"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, prior_obs_exclude=[2, 2])
    with pytest.raises(ValueError, match="prior_obs_exclude needs a flat vector"):
        SkillModelConfig(action_dim=2, obs_spec={"type": "image", "shape": [3, 8, 8]}, prior_obs_exclude=[0])


@pytest.mark.parametrize("decoder", ["open_loop", "closed_loop"])
def test_start_from_previous_action_feeds_it_to_the_first_step(decoder):
    model = make_model(start_from_previous_action=True, decoder=decoder)
    z, skill, prev = th.randn(2, 2), th.tensor([0, 2]), th.randn(2, 2)
    states = th.randn(2, 6, 4) if decoder == "closed_loop" else None
    started, _ = model.decoder(z, skill, 6, step_obs=states, prev_action=prev)
    from_zero, _ = model.decoder(z, skill, 6, step_obs=states)
    assert not th.allclose(started[:, 0], from_zero[:, 0])  # the first action depends on it
    assert th.allclose(from_zero, model.decoder(z, skill, 6, step_obs=states, prev_action=th.zeros(2, 2))[0])
    # step-by-step execution and teacher forcing on the decoder's own actions run the same computation
    state = model.decoder.begin(z, skill, prev_action=prev)
    stepped = th.stack([model.decoder.advance(state, None if states is None else states[:, t])[0] for t in range(6)], 1)
    assert th.allclose(stepped, started, atol=1e-5)
    forced, _ = model.decoder(z, skill, 6, teacher_actions=started.detach(), step_obs=states, prev_action=prev)
    assert th.allclose(forced, started, atol=1e-5)
    if decoder == "open_loop":
        assert th.allclose(model.decode(z, skill, prev_action=prev)[0], started, atol=1e-6)
    # the loss reads the batch's previous actions
    batch = make_batch()
    if states is not None:
        batch["step_obs"] = th.randn(3, 6, 4)
    batch["prev_action"] = th.zeros(3, 2)
    th.manual_seed(1)
    at_zero = model.loss(batch)["recon"]
    batch["prev_action"] = th.full((3, 2), 3.0)
    th.manual_seed(1)
    assert not th.allclose(model.loss(batch)["recon"], at_zero)
    with pytest.raises(ValueError, match="prev_action must be"):
        model.decoder(z, skill, 6, step_obs=states, prev_action=th.zeros(3, 2))


def test_without_start_from_previous_action_the_previous_action_is_ignored():
    model = make_model()
    z, skill = th.randn(2, 2), th.tensor([0, 2])
    assert th.equal(model.decode(z, skill)[0], model.decode(z, skill, prev_action=th.randn(2, 2))[0])
    with pytest.raises(ValueError, match="start_from_previous_action needs an autoregressive decoder"):
        SkillModelConfig(action_dim=2, obs_spec=SPEC, autoregressive=False, start_from_previous_action=True)
