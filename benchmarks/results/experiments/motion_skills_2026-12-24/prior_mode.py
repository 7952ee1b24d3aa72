#!/usr/bin/env python
"""The skill priors' own policy: a fresh PriorSAC of a harness row (its actor starts as a copy of the priors), before
any RL. Evaluates its deterministic policy on the harness's evaluation envs (seeded ``10000 + seed``, as the
0-env-step rows) and saves it, so that ``stage_probe.py --model`` can start from the states the priors reach::

    python prior_mode.py --library LIBRARY [--method M] [--seeds 0,1,2,3] [--episodes 5] [--save prior_0k.zip]

Run from the repository root or anywhere: it finds ``benchmarks/`` beside this folder.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(BENCHMARKS))

from harness.config import builtin, load_config  # noqa: E402
from harness.evaluation import build_model, make_env  # noqa: E402

from sb3_extract.evaluation import evaluate_returns  # noqa: E402

MOTION_ROW = "extract_cl_motion_parts3_no_qvel_12k_auto_alpha_d_gamma095_single_arg_floor4"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library", required=True)
    parser.add_argument("--config", default=str(BENCHMARKS / "configs" / "kitchen_kettle_held.yaml"))
    parser.add_argument("--method", default=MOTION_ROW)
    parser.add_argument("--seeds", default="0,1,2,3")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--save", help="also save the 0-env-step model here (for stage_probe.py --model)")
    args = parser.parse_args()
    config = load_config(args.config)
    section = config[args.method]
    out = {}
    for seed in (int(s) for s in args.seeds.split(",")):
        env = make_env(builtin(config, args.method), args.library, config["env"], 10000 + seed, section.get("wrapper"))
        model, _ = build_model(args.method, env, config, seed, None)
        if args.save and not out:
            model.save(args.save)
        out[seed] = evaluate_returns(model, env, args.episodes, deterministic=True)
        print(seed, json.dumps(out[seed]), flush=True)
    print(json.dumps({"mean": sum(r["mean"] for r in out.values()) / len(out)}))


if __name__ == "__main__":
    main()
