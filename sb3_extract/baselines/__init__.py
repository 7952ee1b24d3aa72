"""Baselines of the kitchen benchmark, built from the library's own parts: SPiRL and behaviour cloning for SAC."""

from sb3_extract.baselines.bc import BCConfig, behaviour_clone_sac, dataset_pairs, make_bc_sac
from sb3_extract.baselines.spirl import (
    SPIRL_HORIZON,
    SPIRL_PRETRAIN_KWARGS,
    SPIRL_SAC_KWARGS,
    fixed_length_extraction,
    fixed_length_segments,
    pretrain_spirl_library,
    spirl_pretrain_config,
)

__all__ = [
    "SPIRL_HORIZON",
    "SPIRL_PRETRAIN_KWARGS",
    "SPIRL_SAC_KWARGS",
    "BCConfig",
    "behaviour_clone_sac",
    "dataset_pairs",
    "fixed_length_extraction",
    "fixed_length_segments",
    "make_bc_sac",
    "pretrain_spirl_library",
    "spirl_pretrain_config",
]
