"""How saturated is a trained PriorSAC's skill choice? At the target task's start state (seed 0), for each model:
the tuned ``alpha_d``, the range of ``pi_d``'s logits, its most likely skill and that skill's probability, the prior's
most likely skill, and ``KL(pi_d || p_d)`` on the mean scale (section 4 of the README).

    python skill_logits.py --library LIBRARY MODEL.zip [MODEL.zip ...]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import torch as th

import sb3_extract
from sb3_extract.algos import PriorSAC
from sb3_extract.library import SkillLibrary
from sb3_extract.wrapper import SkillEnvWrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True, help="the skill library the models trained on")
    parser.add_argument("models", nargs="+", help="PriorSAC zips saved by benchmarks/run.py")
    args = parser.parse_args()
    env = SkillEnvWrapper(gym.make(sb3_extract.KITCHEN_TARGET_ENV_ID, max_episode_steps=280),
                          SkillLibrary.load(args.library), gamma=0.95)
    obs, _ = env.reset(seed=0)
    batch = th.as_tensor(obs[None], dtype=th.float32)
    for path in args.models:
        model = PriorSAC.load(path, env=env, device="cpu")
        alpha_d = model.log_alpha_d.exp().item() if model.log_alpha_d is not None else model.alpha_d
        with th.no_grad():
            policy, prior = model.actor(batch), model.policy.prior(batch)
        logits, probs, prior_probs = policy.logits[0], policy.probs[0], prior.probs[0]
        chosen = int(probs.argmax())
        print(f"{path}: alpha_d {alpha_d:.3f}; pi_d logits span {float(logits.max() - logits.min()):.1f} nats; "
              f"pi_d picks skill {chosen} with {float(probs[chosen]):.6f} (prior {float(prior_probs[chosen]):.3f}); "
              f"the prior's pick {int(prior_probs.argmax())} ({float(prior_probs.max()):.3f}); "
              f"KL_d (mean over skills) {float(policy.kl(prior, 'mean')[0][0]):.3f}")


if __name__ == "__main__":
    main()
