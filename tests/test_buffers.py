"""Semi-MDP replay buffers: discounts and rewards in sampled batches against hand-computed values."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_extract.algos.buffers import DictSkillReplayBuffer, SkillReplayBuffer

th.set_num_threads(1)

GAMMA = 0.9
OBS_SPACE = spaces.Box(-np.inf, np.inf, (1,), np.float32)
ACTION_SPACE = spaces.Box(np.array([0.0, -2.0], np.float32), np.array([2.0, 2.0], np.float32))


def skill_info(rewards: list[float], **extra) -> dict:
    """The info a SkillEnvWrapper gives for a skill that collected ``rewards`` (one per low-level step)."""
    discounted = sum(GAMMA**t * r for t, r in enumerate(rewards))
    return {"skill_steps": len(rewards), "discounted_return": discounted, **extra}


def fill(buffer, n_transitions: int, n_envs: int, dict_obs: bool = False):
    """Add transitions where env ``e`` at step ``i`` runs a skill of ``tau = 1 + (i + e) % 3`` steps of reward 1."""
    expected = {}
    for i in range(n_transitions):
        ids = np.array([[100.0 * e + i] for e in range(n_envs)], dtype=np.float32)
        obs = {"x": ids} if dict_obs else ids
        infos, plain, dones = [], [], []
        for e in range(n_envs):
            tau = 1 + (i + e) % 3
            infos.append(skill_info([1.0] * tau, **({"TimeLimit.truncated": True} if i == 4 else {})))
            plain.append(float(tau))
            dones.append(i in (3, 4))
            expected[100 * e + i] = (tau, float(tau), sum(GAMMA**t for t in range(tau)), i == 3)
        actions = np.zeros((n_envs, 2), dtype=np.float32)
        buffer.add(obs, obs, actions, np.array(plain, dtype=np.float32), np.array(dones), infos)
    return expected


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("dict_obs", [False, True])
def test_smdp_discounts_by_hand(n_envs, dict_obs):
    if dict_obs:
        buffer = DictSkillReplayBuffer(
            50, spaces.Dict({"x": OBS_SPACE}), ACTION_SPACE, device="cpu", n_envs=n_envs, gamma=GAMMA, smdp=True
        )
    else:
        buffer = SkillReplayBuffer(50, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=n_envs, gamma=GAMMA, smdp=True)
    expected = fill(buffer, 6, n_envs, dict_obs)
    samples = buffer.sample(200)
    assert samples.discounts is not None and samples.discounts.shape == (200, 1)
    obs = samples.observations["x"] if dict_obs else samples.observations
    seen = set()
    columns = (obs, samples.rewards, samples.discounts, samples.dones)
    for ident, reward, discount, done in zip(*(column[:, 0].tolist() for column in columns), strict=True):
        tau, _, discounted_return, terminal = expected[int(ident)]
        # e.g. tau = 3: reward 1 + 0.9 + 0.81 = 2.71, discount 0.9^3 = 0.729
        assert discount == pytest.approx(GAMMA**tau)
        assert reward == pytest.approx(discounted_return)
        # step 4 ended by a time limit: not terminal for the critic; step 3 terminated
        assert done == float(terminal)
        seen.add(tau)
    assert seen == {1, 2, 3}
    assert expected[2][2] == pytest.approx(1 + 0.9 + 0.81)  # env 0, step 2: tau = 3


def test_plain_discount_per_decision_by_default():
    # the authors' discount: gamma per decision and the plain reward sum of the skill
    buffer = SkillReplayBuffer(10, OBS_SPACE, ACTION_SPACE, device="cpu", gamma=GAMMA)
    assert buffer.smdp is False
    expected = fill(buffer, 6, 1)
    samples = buffer.sample(50)
    assert th.allclose(samples.discounts, th.full((50, 1), GAMMA))
    for ident, reward in zip(samples.observations[:, 0].tolist(), samples.rewards[:, 0].tolist(), strict=True):
        assert reward == pytest.approx(expected[int(ident)][1])  # undiscounted sum = tau


def test_timeouts_kept_terminal_when_not_handled():
    buffer = SkillReplayBuffer(10, OBS_SPACE, ACTION_SPACE, device="cpu", gamma=GAMMA, handle_timeout_termination=False)
    fill(buffer, 6, 1)
    samples = buffer.sample(100)
    dones = {int(i): d for i, d in zip(samples.observations[:, 0].tolist(), samples.dones[:, 0].tolist(), strict=True)}
    assert dones[4] == 1.0 and dones[3] == 1.0


def test_missing_skill_info_is_an_error():
    buffer = SkillReplayBuffer(10, OBS_SPACE, ACTION_SPACE, device="cpu", gamma=GAMMA, smdp=True)
    with pytest.raises(ValueError, match="SkillEnvWrapper"):
        buffer.add(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{}])
    with pytest.raises(ValueError, match="gamma"):
        SkillReplayBuffer(10, OBS_SPACE, ACTION_SPACE, device="cpu", gamma=1.5)
