"""cProfile of ``PriorSAC.learn`` on a trained library (section 3 of the README): where an env step's time goes.

    python profile_learn.py --library LIBRARY [--single-sample] [--decisions 80]

Warm-up of 60 decisions' worth of env steps (``learning_starts`` 50, so the timed part updates at every decision),
then ``--decisions`` decisions' worth profiled; the 40 most expensive calls by cumulative time are printed.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import gymnasium as gym
import torch as th

import sb3_extract
from sb3_extract.algos import PriorSAC
from sb3_extract.library import SkillLibrary
from sb3_extract.wrapper import SkillEnvWrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True, help="a skill library folder")
    parser.add_argument("--single-sample", action="store_true", help="PriorSAC(per_skill_args=False)")
    parser.add_argument("--decisions", type=int, default=80, help="decisions' worth of env steps to profile")
    args = parser.parse_args()
    th.set_num_threads(1)
    library = SkillLibrary.load(args.library)
    env = SkillEnvWrapper(gym.make(sb3_extract.KITCHEN_TARGET_ENV_ID, max_episode_steps=280), library, gamma=0.95)
    model = PriorSAC("SkillPolicy", env, learning_starts=50, batch_size=256, buffer_size=50_000, seed=0, device="cpu",
                     alpha_d="auto_0.5", target_kl_d=0.05, gamma=0.95, per_skill_args=not args.single_sample)
    model.learn(60 * library.max_skill_len)
    profiler = cProfile.Profile()
    profiler.enable()
    model.learn(args.decisions * library.max_skill_len, reset_num_timesteps=False)
    profiler.disable()
    pstats.Stats(profiler).sort_stats("cumulative").print_stats(40)


if __name__ == "__main__":
    main()
