"""Can a PriorSAC whose skill softmax saturated on a wrong skill come back? Continue a benchmark run from its
checkpoint (model and replay buffer) with ``skill_ratio_floor`` set (or not), and after each chunk of env steps print
the skill choice at the task's start state (as ``../single_sample_default_2026-12-24/skill_logits.py``) and the
deterministic and stochastic return over a few episodes (README section 1).

    python recover.py --library LIB --model model_300000.zip --buffer buffer_300000.pkl --floor 1e-4 \
        --chunks 3 --chunk-steps 10000 --episodes 5
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch as th

BENCHMARKS = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(BENCHMARKS))  # for the harness

from harness.config import load_config  # noqa: E402
from harness.evaluation import evaluate, make_env  # noqa: E402

from sb3_extract.algos import PriorSAC  # noqa: E402

ENV_CFG = load_config(BENCHMARKS / "configs" / "kitchen_kettle_held.yaml")["env"]  # the runs' env section


def skill_choice(model: PriorSAC, obs: th.Tensor) -> dict[str, float]:
    """The policy's skill choice against the prior's at one observation (batch of one)."""
    with th.no_grad():
        policy, prior = model.actor(obs), model.policy.prior(obs)
    probs, prior_probs = policy.probs[0], prior.probs[0]
    chosen = int(probs.argmax())
    alpha_d = model.log_alpha_d.exp().item() if model.log_alpha_d is not None else float(model.alpha_d)
    return {"alpha_d": alpha_d, "logit_span": float(policy.logits[0].max() - policy.logits[0].min()),
            "skill": chosen, "prob": float(probs[chosen]), "prior_prob": float(prior_probs[chosen]),
            "prior_skill": int(prior_probs.argmax()), "kl_d_mean": float(policy.kl(prior, "mean")[0][0])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True)
    parser.add_argument("--model", required=True)
    parser.add_argument("--buffer", required=True)
    parser.add_argument("--floor", type=float, default=None, help="skill_ratio_floor (default: none)")
    parser.add_argument("--chunks", type=int, default=3)
    parser.add_argument("--chunk-steps", type=int, default=10_000)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    th.set_num_threads(1)

    env = make_env("extract_cl", args.library, ENV_CFG, args.seed)
    eval_env = make_env("extract_cl", args.library, ENV_CFG, 10_000 + args.seed)
    model = PriorSAC.load(args.model, env=env, device="cpu")
    model.load_replay_buffer(args.buffer)
    model.skill_ratio_floor = args.floor
    start_obs = th.as_tensor(eval_env.reset(), dtype=th.float32)
    rows = [{"env_steps": model.num_timesteps, **skill_choice(model, start_obs), **evaluate(model, eval_env, args.episodes)}]
    print(json.dumps(rows[-1]), flush=True)
    for _ in range(args.chunks):
        model.learn(args.chunk_steps, reset_num_timesteps=False)
        rows.append({"env_steps": model.num_timesteps, **skill_choice(model, start_obs),
                     **evaluate(model, eval_env, args.episodes)})
        print(json.dumps(rows[-1]), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
