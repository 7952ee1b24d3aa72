#!/usr/bin/env python
"""Kitchen benchmark: EXTRACT vs SPiRL vs flat SAC vs BC+SAC on the same scripted dataset, measured in env steps.

``extract_cl`` and ``spirl_cl`` are their closed-loop variants: the same settings with a decoder that sees the state
at every step (``pretrain.decoder: closed_loop``), unless the config gives them sections of their own. ``oracle``
is the ceiling: the scripted expert on the target task from the env's start (one row at 0 env steps, 20 episodes
without and 20 with the dataset's action noise). ``sac`` and ``oracle`` need no dataset: alone, they build none.

Run a sweep (method x seed), evaluating every ``--eval-every`` environment steps::

    python benchmarks/run.py --methods extract,spirl,sac,bc_sac --seeds 0,1,2 --env-steps 300000 \\
        --eval-every 10000 --eval-episodes 5 [--dataset PATH] [--out benchmarks/results] [--jobs 2]
    python benchmarks/run.py report [--out benchmarks/results] [--table T[,T2]] [--methods M,...] [--name NAME]

Each evaluation runs ``--eval-episodes`` episodes with the deterministic policy and as many with the stochastic one
and appends one row to ``<out>/kitchen.csv``::

    method,seed,env_steps,return,return_stochastic,return_std,return_stochastic_std,actual_env_steps,
    train_wall_s,train_env_steps_per_s,eval_wall_s,config

``env_steps`` is the evaluation milestone (0, E, 2E, ...); ``actual_env_steps`` the model's counter (a skill can
overshoot a milestone by up to its length); ``return`` is the deterministic mean undiscounted return (0..4);
``train_wall_s`` is the cumulative wall-clock of ``learn()`` (evaluations, checkpoints and the offline stages
excluded); ``config`` a hash of the method's settings.

A few episodes per milestone keep the curves cheap but move a seed's mean by a subtask from one evaluation to the
next. ``--final-episodes N`` evaluates each run at its budget once more, with ``N`` episodes per policy mode on an
env seeded ``20000 + seed`` (the milestones use ``10000 + seed``), one row per run in ``<out>/<table>_final.csv``
(the columns above up to ``return_stochastic_std``, then ``episodes,eval_wall_s,config``); a finished sweep rerun with
the flag only evaluates. ``--final-at 300000,1000000`` does the same at those milestones of a longer run (their
models are kept beside the latest checkpoint until evaluated, and after). ``report`` adds those rows' table.

Resuming: rows already in the CSV (same method, seed, milestone) are never recomputed; after every evaluation a run
saves its model and replay buffer (``<out>/cache/runs/<method>/seed<k>/``; another ``--table``'s under
``<out>/cache/runs/<table>/``), so an interrupted run resumes from its
last evaluation (the episode in progress is dropped). Shared artifacts are built once, in the parent process, and
cached under ``<out>/cache``: the dataset, the EXTRACT extraction and the EXTRACT and SPiRL libraries.

Ablations: a config's ``variants`` section adds methods that are a built-in method's section with some keys merged
over it (``extract_kl_sum: {base: extract, algo: {kl_reduction: sum}}``); ``base_config: kitchen.yaml`` takes the
other sections from another file, and ``--table ablations`` writes ``<out>/ablations.csv`` (and ``report --table``
its plot and table). Variants that keep their base's ``pretrain``, ``cluster`` and ``embedder`` reuse its library::

    python benchmarks/run.py --config benchmarks/configs/ablations.yaml --table ablations \\
        --methods extract_kl_sum,extract_smdp --seeds 0 --env-steps 150000

``report`` writes ``<out>/kitchen.png`` (mean +- std over seeds vs env steps, deterministic and stochastic panels)
and ``<out>/kitchen.md`` (returns at 100k/300k/1M env steps, env steps to reach returns 1, 2, 3, training
wall-clock and env steps/s). ``--methods`` keeps some rows; ``--table a,b --name NAME`` reports rows of several
tables together as ``<out>/NAME.png`` and ``.md`` (a variant world's rows beside the main table's SAC and oracle,
which do not use the data; a method in several tables takes its rows from the first, and the report says which).

This file is the command line; the harness is the package beside it: ``harness/config.py`` (methods, variants, YAML,
budgets), ``harness/sweep.py`` (shared stages, then the runs), ``harness/evaluation.py`` (one resumable run),
``harness/results.py`` (the CSV) and ``harness/report.py`` (plot and table).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent
REPO = BENCHMARKS.parent
for path in (REPO, BENCHMARKS):  # `python benchmarks/run.py` from a checkout without an install; the harness package
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

from harness.config import DEFAULT_CONFIG, METHODS, TASK  # noqa: E402
from harness.report import write_report  # noqa: E402
from harness.sweep import sweep  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    from sb3_extract._notices import quiet_entry_point

    quiet_entry_point()  # gymnasium-robotics' Adroit reward notice, here and in the workers
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        parser = argparse.ArgumentParser(prog="run.py report", description="Plot and table of a finished sweep")
        parser.add_argument("--out", default="benchmarks/results", help="results folder holding <table>.csv")
        parser.add_argument("--table", default=TASK,
                            help="results table name (<table>.csv; e.g. ablations), or several separated by commas")
        parser.add_argument("--methods", default=None, help="comma-separated methods to report (default: all rows)")
        parser.add_argument("--name", default=None, help="report name, <out>/<name>.png and .md (default: the table's)")
        args = parser.parse_args(argv[1:])
        methods = [m for m in args.methods.split(",") if m] if args.methods else None
        try:
            png, md = write_report(Path(args.out), args.table, methods, args.name)
        except (ValueError, FileNotFoundError) as error:
            parser.error(str(error))
        print(f"wrote {png} and {md}")
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated subset of {','.join(METHODS)}")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    parser.add_argument("--env-steps", type=int, default=300_000, help="env-step budget of every method")
    parser.add_argument("--budget", action="append", default=[], metavar="METHOD=STEPS",
                        help="another budget for one method (repeatable), e.g. --budget sac=100000")
    parser.add_argument("--eval-every", type=int, default=10_000, help="evaluate every this many env steps")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation and policy mode")
    parser.add_argument("--final-episodes", type=int, default=0, metavar="N",
                        help="once a run is at its budget, evaluate it again with N episodes per policy mode on "
                             "starts of their own (<table>_final.csv; 0: no final evaluation)")
    parser.add_argument("--final-at", default="", metavar="STEPS",
                        help="comma-separated milestones that get a final evaluation too (their models are kept), "
                             "e.g. 300000,1000000 for a run to 3M")
    parser.add_argument("--dataset", default=None, help="kitchen Minari dataset folder (default: generate one)")
    parser.add_argument("--out", default="benchmarks/results", help="results folder (CSV, plot, table, cache/)")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML settings of the methods (and variants)")
    parser.add_argument("--table", default=TASK, help="name of the results table: <out>/<table>.csv, .md, .png")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (processes)")
    parser.add_argument("--time-limit-min", type=float, default=0.0,
                        help="do not start a training chunk that would end after this many minutes (0: no limit)")
    return sweep(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
