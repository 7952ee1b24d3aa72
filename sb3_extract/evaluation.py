"""Policy evaluation in environment episodes: the one wrapper of SB3's ``evaluate_policy`` the demo and the benchmark
harness share."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["evaluate_returns"]


def evaluate_returns(model: Any, env: Any, episodes: int, deterministic: bool = False) -> dict[str, float]:
    """
    Run ``episodes`` episodes and summarise their undiscounted returns. With :class:`~sb3_extract.wrapper.SkillEnvWrapper`
    inside a ``Monitor``-wrapped env the returns are the low-level ones (``Monitor`` sees every env step).

    :param model: an SB3 model (``PriorSAC``, ``SAC``, ...)
    :param env: the evaluation env (a VecEnv or a gym env)
    :param episodes: number of episodes
    :param deterministic: act with the policy's mode instead of sampling
    :return: ``mean``, ``std`` and ``max`` of the episode returns, and ``episodes``
    """
    from stable_baselines3.common.evaluation import evaluate_policy

    returns, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=deterministic,
                                 return_episode_rewards=True, warn=False)
    values = np.asarray(returns, dtype=np.float64)
    return {"mean": float(values.mean()), "std": float(values.std()), "max": float(values.max()), "episodes": episodes}
