#!/usr/bin/env python
"""Per-subtask skill replay of every kept checkpoint of a library's pretraining run.

The final library holds the epoch that ``best_metric`` (held-out free-running reconstruction) chose; this asks
whether another epoch replays the data better. Each checkpoint's weights go into a copy of the final library
(``<run>/checkpoint_libraries/epoch_N``), which ``benchmarks/skill_replay.py --per-subtask`` then replays::

    python checkpoint_replay.py --run CACHE/library_extract_cl_<key> --dataset DATA --extraction EXTRACTION \
        --episodes 20 --out out/checkpoint_replay.json [--every 2]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[4]


def checkpoint_library(run: Path, checkpoint: Path) -> Path:
    """The final library with the checkpoint's model weights (written once)."""
    import torch as th

    from sb3_extract.library import SkillLibrary

    folder = run / "checkpoint_libraries" / checkpoint.stem
    if not (folder / "library.json").exists():
        library = SkillLibrary.load(run / "final_library")
        state = th.load(checkpoint, map_location="cpu", weights_only=True)
        library.model.load_state_dict(state["model"])
        library.save(folder)
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", required=True, type=Path)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--extraction", required=True)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--every", type=int, default=1, help="replay every n-th checkpoint (and the last)")
    parser.add_argument("--out", required=True, type=Path)
    args = parser.parse_args()
    checkpoints = sorted((args.run / "checkpoints").glob("epoch_*.pt"))
    chosen = checkpoints[args.every - 1 :: args.every]
    if checkpoints and checkpoints[-1] not in chosen:
        chosen.append(checkpoints[-1])
    results = json.loads(args.out.read_text()) if args.out.exists() else {}  # resumes
    targets = [("final_library", args.run / "final_library")] + [(c.stem, c) for c in chosen]
    for name, source in targets:
        if name in results:
            continue
        library = source if name == "final_library" else checkpoint_library(args.run, source)
        out = args.out.parent / f"{args.out.stem}_{name}.json"
        subprocess.run([sys.executable, str(REPO / "benchmarks" / "skill_replay.py"), "--library", str(library),
                        "--dataset", args.dataset, "--extraction", args.extraction, "--episodes", str(args.episodes),
                        "--per-subtask", "--json", str(out)], check=True, stdout=subprocess.DEVNULL)
        replayed = json.loads(out.read_text())
        attempts = replayed["subtasks"]["attempts"]
        results[name] = {
            "whole_episodes": replayed["summary"],
            "per_subtask": replayed["subtasks"]["per_subtask"],
            # the measure: subtasks the skills complete, as a share of those the recorded actions complete
            "of_raw": sum(a["skills"] for a in attempts) / max(sum(a["raw"] for a in attempts), 1),
            "priors_of_raw": sum(a["priors"] for a in attempts) / max(sum(a["raw"] for a in attempts), 1),
        }
        args.out.write_text(json.dumps(results, indent=1))
        print(name, f"of raw {results[name]['of_raw']:.3f}", json.dumps(replayed["summary"]), flush=True)


if __name__ == "__main__":
    main()
