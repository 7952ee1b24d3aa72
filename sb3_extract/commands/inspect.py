"""``sb3-extract inspect``: print a skill library's metadata."""

from __future__ import annotations

import argparse
import json

NAME = "inspect"
HELP = "Print a skill library's metadata (skills, spaces, embedder, training statistics)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("library", help="folder of a skill library")
    parser.add_argument("--json", action="store_true", help="print the full metadata as JSON")


def run(args: argparse.Namespace) -> int:
    from sb3_extract.library import SkillLibrary

    library = SkillLibrary.load(args.library, device="cpu")
    meta = library.metadata()
    meta["has_clustering"] = library.clustering is not None
    meta["path"] = library.path
    if args.json:
        print(json.dumps(meta, indent=2, sort_keys=True))
        return 0
    config = library.config
    print(f"Skill library {library.path}")
    print(
        f"  skills K={config.n_skills}, z_dim={config.z_dim}, max_len={config.max_len}, "
        f"max_skill_len={library.max_skill_len}, progress_threshold={library.progress_threshold}, z_max={library.z_max}"
    )
    print(f"  actions: {config.action_dim}-d, low={library.action_low.tolist()}, high={library.action_high.tolist()}")
    squash = "not squashed" if config.arg_bound is None else f"squashed to +-{config.arg_bound}"
    print(
        f"  decoder: {config.decoder}, autoregressive={config.autoregressive}, trained {config.decoder_training}; "
        f"arguments {squash}"
    )
    print(f"  prior observations: {json.dumps(config.obs_spec)}; cond_dim={config.cond_dim}")
    print(
        f"  env_id: {library.env_id}; embedder: {json.dumps(library.embedder.get('name', library.embedder))}; "
        f"clustering saved: {library.clustering is not None}"
    )
    n_params = sum(p.numel() for p in library.model.parameters())
    print(f"  parameters: {n_params}")
    for stage in ("pretrain", "finetune"):
        stats = library.stats.get(stage)
        if stats:
            print(
                f"  {stage}: {stats.get('epochs')} epochs, {stats.get('steps')} steps, "
                f"segments per skill {stats.get('segments_per_skill')}, mean lengths "
                f"{[round(x, 1) for x in stats.get('mean_length_per_skill', [])]}"
            )
            for key, value in sorted(stats.get("final_losses", {}).items()):
                print(f"    {key}: {value:.5f}")
    return 0
