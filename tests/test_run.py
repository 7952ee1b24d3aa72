"""PriorSAC runs (sb3-contrib style): spaces, vec envs, options, callbacks, logging, and a learning sanity check."""

import csv
import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_extract.algos import PriorSAC
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import SkillEnvWrapper

th.set_num_threads(1)

FAST = dict(learning_starts=40, batch_size=16, buffer_size=500, policy_kwargs=dict(net_arch=[32, 32]))


def skill_env(library=None, gamma=0.99, n_skills=3, env=None, **library_kwargs):
    env = env if env is not None else PointGoalEnv(max_steps=40)
    library = library or make_tiny_library(env.observation_space, env.action_space, n_skills=n_skills, **library_kwargs)
    return SkillEnvWrapper(Monitor(env), library, gamma=gamma)


def test_learn_counts_env_steps():
    env = skill_env()
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST).learn(300)
    # num_timesteps counts low-level steps: the sum of the skill lengths, several per decision
    assert model.num_timesteps >= 300
    assert model.num_decisions < model.num_timesteps
    skill_steps = np.array(model._skill_len_buffer)
    assert skill_steps.min() >= 1 and skill_steps.max() <= 5
    assert model.replay_buffer.size() == model.num_decisions
    assert model._n_updates > 0
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert action.shape == (3,) and action[0] in (0.0, 1.0, 2.0) and np.all(np.abs(action[1:]) <= 2.0)
    env.step(action)


@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
def test_learn_with_two_envs(tmp_path, vec_env_cls):
    base = PointGoalEnv(max_steps=40)
    library = make_tiny_library(base.observation_space, base.action_space)
    library.save(tmp_path / "library")
    vec_env_kwargs = dict(start_method="fork") if vec_env_cls is SubprocVecEnv else None
    vec_env = make_vec_env(
        PointGoalEnv,
        n_envs=2,
        seed=0,
        env_kwargs=dict(max_steps=40),
        vec_env_cls=vec_env_cls,
        vec_env_kwargs=vec_env_kwargs,
        wrapper_class=SkillEnvWrapper,
        wrapper_kwargs=dict(library=str(tmp_path / "library")),
    )
    try:
        model = PriorSAC("SkillPolicy", vec_env, seed=0, **FAST).learn(300)
        assert model.num_timesteps >= 300
        assert model.library_path == str(tmp_path / "library")
        assert model.replay_buffer.size() * 2 == model.num_decisions
        actions, _ = model.predict(vec_env.reset(), deterministic=False)
        assert actions.shape == (2, 3)
        vec_env.step(actions)
    finally:
        vec_env.close()


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(per_skill_args=True),
        dict(skill_ratio_floor=None),
        dict(smdp=True),
        dict(kl_reduction="sum"),
        dict(alpha_z="auto_0.5", target_kl=0.5),
        dict(alpha_d=0.0, alpha_z=0.0, train_freq=(1, "episode"), gradient_steps=-1),
    ],
)
def test_options(kwargs):
    model = PriorSAC("SkillPolicy", skill_env(), seed=0, **FAST, **kwargs).learn(250)
    assert model._n_updates > 0
    if "alpha_z" in kwargs and isinstance(kwargs["alpha_z"], str):
        assert model.log_alpha_z is not None
        # the weight moved from its initial value toward the target divergence
        assert not np.isclose(model.log_alpha_z.exp().item(), 0.5)


@pytest.mark.parametrize("floor", [None, 1e-3])
def test_skill_ratio_floor_brings_a_saturated_skill_choice_back(floor):
    # the skill policy pushed 60 nats onto skill 0: without a floor its gradients are ~e^-60 and it stays there
    # whatever the KL; with one it comes back to within the floor of the prior on every stored state
    # (Adam at a higher learning rate than the default, so that 300 updates can undo 60 nats)
    model = PriorSAC("SkillPolicy", skill_env(), seed=0, skill_ratio_floor=floor, learning_rate=1e-2, **FAST).learn(100)
    with th.no_grad():
        model.actor.skill_net.net[-1].bias[0] += 60.0
    obs = th.as_tensor(model.replay_buffer.observations[: model.replay_buffer.size(), 0])

    def smallest_log_ratio() -> float:
        with th.no_grad():
            log_pi = th.log_softmax(model.actor(obs).logits, dim=-1)
            log_prior = th.log_softmax(model.policy.prior(obs).logits, dim=-1)
        return float((log_pi - log_prior).min())

    assert smallest_log_ratio() < -50
    model.train(gradient_steps=300, batch_size=16)
    if floor is None:
        assert smallest_log_ratio() < -50
    else:
        assert smallest_log_ratio() > math.log(floor) - 0.5


def test_overlapped_updates_match_sequential_count(tmp_path):
    # fixed-length skills (tau = 5): 300 env steps are 60 decisions; updates are due once num_timesteps > 40,
    # i.e. after decisions 9..60, whether they run between skills or while the next skill executes
    counts = []
    for overlap in (True, False):
        env = skill_env(use_progress=False)
        path = tmp_path / f"library_{overlap}"
        env.library.save(path)
        model = PriorSAC("SkillPolicy", env, library=str(path), overlap_updates=overlap, seed=0, **FAST).learn(300)
        assert model.num_timesteps == 300 and model.num_decisions == 60
        counts.append(model._n_updates)
    assert counts == [52, 52]


def test_single_skill_is_spirl():
    # K = 1, fixed-length skills, auto-tuned alpha_z: the SPiRL baseline as a configuration
    env = skill_env(n_skills=1, use_progress=False)
    model = PriorSAC("SkillPolicy", env, seed=0, alpha_z="auto", target_kl=1.0, **FAST).learn(250)
    assert set(np.array(model._skill_len_buffer).tolist()) <= {5}
    action, _ = model.predict(env.reset(seed=0)[0])
    assert action[0] == 0.0


def test_dict_and_image_observations():
    class DictPointEnv(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = spaces.Dict({"state": env.observation_space, "language": spaces.Box(-1, 1, (3,))})

        def observation(self, obs):
            return {"state": obs, "language": np.ones(3, dtype=np.float32)}

    class ImagePointEnv(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = spaces.Box(0, 255, (3, 8, 8), dtype=np.uint8)

        def observation(self, obs):
            return np.full((3, 8, 8), int(100 * obs[0]) % 256, dtype=np.uint8)

    for wrapper, policy in ((DictPointEnv, "MultiInputSkillPolicy"), (ImagePointEnv, "CnnSkillPolicy")):
        env = skill_env(env=wrapper(PointGoalEnv(max_steps=20)))
        model = PriorSAC(policy, env, seed=0, **FAST).learn(120)
        assert model._n_updates > 0
        obs, _ = env.reset(seed=0)
        assert model.predict(obs, deterministic=True)[0].shape == (3,)
        with pytest.raises(ValueError, match=policy):
            PriorSAC("SkillPolicy", env)


def test_warmup_samples_come_from_the_priors():
    env = skill_env()
    library = env.library
    # make the skill prior almost surely choose skill 2
    last = [m for m in library.model.skill_prior.net if isinstance(m, th.nn.Linear)][-1]
    with th.no_grad():
        last.bias.copy_(th.tensor([-20.0, -20.0, 20.0]))
    model = PriorSAC("SkillPolicy", env, seed=0, **dict(FAST, learning_starts=10_000)).learn(200)
    skills = model.replay_buffer.actions[: model.replay_buffer.size(), 0, 0]
    assert len(skills) > 10 and np.all(skills == 2.0)


def test_policy_starts_as_the_prior_and_priors_stay_frozen():
    env = skill_env()
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST)
    obs = th.as_tensor(np.stack([env.reset(seed=i)[0] for i in range(4)]))
    with th.no_grad():
        kl_skill, kl_arg = model.actor(obs).kl(model.policy.prior(obs))
    assert th.allclose(kl_skill, th.zeros(4), atol=1e-6) and th.allclose(kl_arg, th.zeros(4, 3), atol=1e-6)
    prior_before = {k: v.clone() for k, v in model.policy.prior.state_dict().items()}
    actor_before = {k: v.clone() for k, v in model.actor.state_dict().items()}
    library_before = {k: v.clone() for k, v in env.library.model.state_dict().items()}
    model.learn(200)
    assert all(th.equal(prior_before[k], v) for k, v in model.policy.prior.state_dict().items())
    assert all(th.equal(library_before[k], v) for k, v in env.library.model.state_dict().items())
    assert any(not th.equal(actor_before[k], v) for k, v in model.actor.state_dict().items())
    assert not any(p.requires_grad for p in model.policy.prior.parameters())


def test_actor_waits_for_actor_learning_starts_while_the_critics_learn():
    # before actor_learning_starts only the critics move; after it the actor does too, and the alpha_z tuner
    env = skill_env()
    model = PriorSAC("SkillPolicy", env, seed=0, alpha_z="auto", actor_learning_starts=250, **FAST)
    actor_before = {k: v.clone() for k, v in model.actor.state_dict().items()}
    critic_before = {k: v.clone() for k, v in model.critic.state_dict().items()}
    alpha_before = model.log_alpha_z.detach().clone()
    model.learn(200)
    assert model._n_updates > 0 and model.num_timesteps < 250
    assert all(th.equal(actor_before[k], v) for k, v in model.actor.state_dict().items())
    assert any(not th.equal(critic_before[k], v) for k, v in model.critic.state_dict().items())
    assert th.equal(alpha_before, model.log_alpha_z.detach())
    model.learn(200, reset_num_timesteps=False)
    assert any(not th.equal(actor_before[k], v) for k, v in model.actor.state_dict().items())
    assert not th.equal(alpha_before, model.log_alpha_z.detach())
    with pytest.raises(ValueError, match="actor_learning_starts"):
        PriorSAC("SkillPolicy", env, actor_learning_starts=-1)


def test_auto_alpha_d_follows_the_skill_kl_and_is_saved(tmp_path):
    # the dual loss raises alpha_d while E KL(pi_d || p_d) is above target_kl_d and lowers it below
    env = skill_env()
    strict = PriorSAC("SkillPolicy", env, seed=0, alpha_d="auto_0.1", target_kl_d=0.0, **FAST).learn(300)
    loose = PriorSAC("SkillPolicy", env, seed=0, alpha_d="auto_0.1", target_kl_d=10.0, **FAST).learn(300)
    assert strict.log_alpha_d.item() > np.log(0.1) > loose.log_alpha_d.item()
    assert strict.alpha_d_optimizer is not None and strict.alpha_d_tensor is None
    strict.save(tmp_path / "model.zip")
    loaded = PriorSAC.load(tmp_path / "model.zip", env=env)
    assert loaded.alpha_d == "auto_0.1" and th.allclose(loaded.log_alpha_d, strict.log_alpha_d)
    fixed = PriorSAC("SkillPolicy", env, seed=0, alpha_d=0.3, **FAST)
    assert fixed.log_alpha_d is None and fixed.alpha_d_tensor.item() == pytest.approx(0.3)
    with pytest.raises(ValueError, match="alpha_d"):
        PriorSAC("SkillPolicy", env, alpha_d="fixed")
    with pytest.raises(ValueError, match="alpha_d"):
        PriorSAC("SkillPolicy", env, alpha_d=-0.1)


def test_predict_prior_mode_is_the_untrained_policy():
    env = skill_env()
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST)
    obs = np.stack([env.reset(seed=i)[0] for i in range(4)])
    mode = model.policy.predict_prior(obs, deterministic=True)
    np.testing.assert_allclose(mode, model.predict(obs, deterministic=True)[0], atol=1e-6)
    np.testing.assert_array_equal(mode, model.policy.predict_prior(obs, deterministic=True))
    assert mode.shape == (4, 1 + env.library.z_dim) and np.all(np.abs(mode[:, 1:]) < env.library.z_max)


def test_closed_loop_library_trains():
    env = skill_env(decoder="closed_loop")
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST).learn(250)
    assert model._n_updates > 0 and model.num_timesteps >= 250
    assert env.library.closed_loop


def test_kl_mean_is_the_sum_with_alphas_over_k_and_z():
    # alpha * mean-KL == (alpha / K) * sum-KL (skills) and (alpha / Z) * sum-KL (arguments): identical updates
    params = []
    for reduction, alpha_d, alpha_z in (("mean", 0.3, 0.2), ("sum", 0.3 / 3, 0.2 / 2)):
        model = PriorSAC("SkillPolicy", skill_env(), seed=0, **FAST, kl_reduction=reduction, alpha_d=alpha_d,
                         alpha_z=alpha_z, overlap_updates=False)
        params.append(th.cat([p.detach().flatten() for p in model.actor.parameters()]))
        model.learn(150)
        params.append(th.cat([p.detach().flatten() for p in model.actor.parameters()]))
    assert not th.allclose(params[0], params[1])  # the actor did move
    assert th.allclose(params[1], params[3], atol=1e-5)


def test_authors_defaults():
    model = PriorSAC("SkillPolicy", skill_env(), seed=0)
    assert model.kl_reduction == "mean" and model.smdp is False and model.replay_buffer.smdp is False
    assert model.policy.net_arch == [256] * 5 and model.policy.arg_layer == 0
    assert model.learning_starts == 1000
    assert model.per_skill_args is False  # the paper's single sample
    assert model.skill_ratio_floor == 1e-4  # not the authors': a floor that keeps the skill choice recoverable


@pytest.mark.parametrize("arg_layer", [0, 1])
def test_critic_per_skill_matches_one_argument_per_call(arg_layer):
    env = skill_env()
    fast = {**FAST, "policy_kwargs": dict(net_arch=[32, 32], arg_layer=arg_layer)}
    critic = PriorSAC("SkillPolicy", env, seed=0, **fast).critic
    obs = th.as_tensor(np.stack([env.reset(seed=i)[0] for i in range(4)]))
    z = th.randn(4, 3, 2)
    per_skill = critic.per_skill(obs, z)
    for q_net_index, q_values in enumerate(per_skill):
        assert q_values.shape == (4, 3)
        for d in range(3):
            # head d evaluated at z_d equals column d of the all-heads pass at z_d
            expected = critic(obs, z[:, d])[q_net_index][:, d]
            assert th.allclose(q_values[:, d], expected, atol=1e-6)


@pytest.mark.parametrize("per_skill_args", [False, True])
def test_argument_gradient_reaches_the_sampled_skill_or_every_skill(per_skill_args):
    # min_i Q_i,d(s, z_d) for the actor: the single sample evaluates every head at ONE skill's argument, so the
    # gradient of Q reaches one skill's argument mean per state; per skill, every skill's own argument
    env = skill_env()
    model = PriorSAC("SkillPolicy", env, seed=0, per_skill_args=per_skill_args, **FAST)
    obs = th.as_tensor(np.stack([env.reset(seed=i)[0] for i in range(8)]))
    dist = model.actor(obs)
    dist.mean.retain_grad()
    q_values = model._min_q(model.critic, obs, dist)
    assert q_values.shape == (8, 3)
    q_values.sum().backward()
    skills_with_gradient = (dist.mean.grad.abs().sum(dim=-1) > 0).sum(dim=-1)
    assert skills_with_gradient.tolist() == [3 if per_skill_args else 1] * 8


def test_logs_callbacks_and_progress_bar(tmp_path):
    env = skill_env()
    eval_env = skill_env(library=env.library)
    model = PriorSAC("SkillPolicy", env, seed=0, **FAST)
    model.set_logger(configure(str(tmp_path / "logs"), ["csv"]))
    callbacks = [
        EvalCallback(eval_env, eval_freq=30, n_eval_episodes=2, log_path=str(tmp_path / "eval")),
        CheckpointCallback(save_freq=30, save_path=str(tmp_path / "ckpt"), name_prefix="prior_sac"),
    ]
    model.learn(400, callback=callbacks, log_interval=1, progress_bar=True)
    assert callbacks[0].n_calls > 0 and np.isfinite(callbacks[0].last_mean_reward)
    assert (tmp_path / "eval" / "evaluations.npz").is_file()
    assert len(list((tmp_path / "ckpt").glob("prior_sac_*_steps.zip"))) >= 1
    with open(tmp_path / "logs" / "progress.csv") as handle:
        columns = set(next(csv.reader(handle)))
    for key in (
        "time/env_steps",
        "time/decisions",
        "time/fps",
        "train/actor_loss",
        "train/critic_loss",
        "train/kl_skill",
        "train/kl_arg",
        "train/alpha_z",
        "train/skill_entropy",
        "rollout/skill_length",
        "rollout/ep_rew_mean",
        "rollout/success_rate",
    ):
        assert key in columns, key


@pytest.mark.parametrize("saturated", [False, True])
def test_warns_when_the_skill_prior_is_saturated(saturated, recwarn):
    env = skill_env()
    if saturated:  # logits spread by hundreds of nats: the copied policy's softmax passes no gradient
        with th.no_grad():
            last = [m for m in env.library.model.skill_prior.net.modules() if isinstance(m, th.nn.Linear)][-1]
            last.weight.mul_(1e4)
    PriorSAC("SkillPolicy", env, seed=0, **FAST).learn(100)
    messages = [str(w.message) for w in recwarn if "skill prior is saturated" in str(w.message)]
    assert len(messages) == (1 if saturated else 0)
    if saturated:
        assert "skill_prior_smoothing" in messages[0]


def test_clear_errors():
    plain = Monitor(PointGoalEnv())
    with pytest.raises(ValueError, match="SkillEnvWrapper"):
        PriorSAC("SkillPolicy", plain)
    with pytest.raises(ValueError, match="gamma"):
        PriorSAC("SkillPolicy", skill_env(gamma=0.9), gamma=0.99, smdp=True)
    PriorSAC("SkillPolicy", skill_env(gamma=0.9), gamma=0.99)  # the default per-decision discounting ignores it
    env = skill_env()
    other = make_tiny_library(env.observation_space, env.env.action_space, n_skills=4)
    with pytest.raises(ValueError, match="4 skills"):
        PriorSAC("SkillPolicy", env, library=other)
    with pytest.raises(ValueError, match="action_noise"):
        PriorSAC("SkillPolicy", env, action_noise=object())
    with pytest.raises(ValueError, match="alpha_z"):
        PriorSAC("SkillPolicy", env, alpha_z="fixed")
    with pytest.raises(ValueError, match="kl_reduction"):
        PriorSAC("SkillPolicy", env, kl_reduction="batchmean")
    with pytest.raises(ValueError, match="arg_layer"):
        PriorSAC("SkillPolicy", env, policy_kwargs=dict(net_arch=[32, 32], arg_layer=2))


class FirstActionEnv(gym.Env):
    """One decision per episode from a fixed state: the return is the sum of the first action coordinate."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return np.array([0.5, -0.5], dtype=np.float32), {}

    def step(self, action):
        self._t += 1
        return np.array([0.5, -0.5], dtype=np.float32), float(action[0]), False, self._t >= 5, {}


def greedy_return(model, env) -> float:
    obs, _ = env.reset(seed=0)
    return env.step(model.predict(obs, deterministic=True)[0])[1]


@pytest.mark.parametrize("per_skill_args", [False, True])
def test_learning_sanity(per_skill_args):
    library = make_tiny_library(FirstActionEnv.observation_space, FirstActionEnv.action_space, use_progress=False, seed=3)
    env = SkillEnvWrapper(FirstActionEnv(), library, gamma=0.9, max_skill_len=5)
    # the best return any (d, z) on a grid reaches
    grid = np.linspace(-2, 2, 9)
    best = max(
        env.step(np.array([d, z1, z2], dtype=np.float32))[1] if env.reset() else 0.0
        for d in range(3)
        for z1 in grid
        for z2 in grid
    )
    model = PriorSAC(
        "SkillPolicy",
        env,
        seed=0,
        learning_starts=100,
        batch_size=32,
        gamma=0.9,
        learning_rate=3e-3,
        per_skill_args=per_skill_args,
        policy_kwargs=dict(net_arch=[32, 32]),
    )
    before = greedy_return(model, env)
    model.learn(1500)
    after = greedy_return(model, env)
    assert after > before + 0.5 * (best - before), (before, after, best)
