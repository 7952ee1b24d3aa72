"""PriorSAC is deterministic on CPU with a fixed seed (same actions, same weights)."""

import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor

from sb3_extract.algos import PriorSAC
from sb3_extract.testing import PointGoalEnv, make_tiny_library
from sb3_extract.wrapper import SkillEnvWrapper

th.set_num_threads(1)


def run(seed: int, per_skill_args: bool = True):
    env = PointGoalEnv(max_steps=30)
    library = make_tiny_library(env.observation_space, env.action_space, seed=0)
    env = SkillEnvWrapper(Monitor(env), library)
    model = PriorSAC(
        "SkillPolicy",
        env,
        seed=seed,
        learning_starts=30,
        batch_size=16,
        per_skill_args=per_skill_args,
        policy_kwargs=dict(net_arch=[32, 32]),
        device="cpu",
    )
    model.learn(200)
    obs = np.stack([env.reset(seed=i)[0] for i in range(4)])
    stochastic = model.predict(obs, deterministic=False)[0]  # uses the torch RNG after learning
    deterministic = model.predict(obs, deterministic=True)[0]
    stored = model.replay_buffer.actions[: model.replay_buffer.size()].copy()
    return stochastic, deterministic, stored, {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_deterministic_with_seed():
    for per_skill_args in (True, False):
        first, second = run(3, per_skill_args), run(3, per_skill_args)
        for a, b in zip(first[:3], second[:3], strict=True):
            np.testing.assert_array_equal(a, b)
        assert all(th.equal(v, second[3][k]) for k, v in first[3].items())
    # a different seed gives a different run
    assert not np.array_equal(run(4)[2], first[2])
