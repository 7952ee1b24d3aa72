"""``sb3-extract extract``: dataset -> embeddings (cached) -> K-means -> smoothed labels -> skill segments."""

from __future__ import annotations

import argparse
import dataclasses

from sb3_extract.commands.common import add_config_argument, dataset_spec
from sb3_extract.commands.config import add_dataclass_arguments, load_yaml_config, resolve
from sb3_extract.offline.cluster import ClusterConfig
from sb3_extract.offline.extract import ExtractOptions, extract_to_folder

NAME = "extract"
HELP = "Extract skills from a dataset: embed frames (cached), cluster, smooth and segment; write an extraction folder."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    add_dataclass_arguments(parser, ExtractOptions)
    add_dataclass_arguments(parser, ClusterConfig)


def run(args: argparse.Namespace) -> int:
    options, cluster_config = resolve(args, [ExtractOptions, ClusterConfig], load_yaml_config(args.config))
    if options.dataset is None:  # the scripted kitchen dataset, if generated; else an error naming --dataset
        options = dataclasses.replace(options, dataset=dataset_spec(None))
    result, n_kept = extract_to_folder(options, cluster_config)
    stats = result.stats
    print(
        f"Extracted {stats['n_segments']} segments of {cluster_config.n_skills} skills from {n_kept} trajectories "
        f"({stats['n_frames']} frames); segments per skill {stats['segments_per_skill']}, "
        f"silhouette {stats['silhouette']}. Wrote {options.out}"
    )
    return 0
