"""Tiny generated trajectory data for the pretraining, fine-tuning and CLI tests.

Each trajectory is a PointGoalEnv-like point (obs ``[x, y, gx, gy]``, actions 2-d in [-1, 1]) that first moves
right, then up: two clear skills.
"""

from __future__ import annotations

import numpy as np

from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset


def make_dataset(
    n_traj: int = 6,
    length: int = 24,
    seed: int = 0,
    act_dim: int = 2,
    images: bool = False,
    image_size: int = 16,
    language: bool = False,
) -> TrajectoryDataset:
    rng = np.random.default_rng(seed)
    trajectories = []
    for i in range(n_traj):
        switch = int(rng.integers(length // 3, 2 * length // 3))
        actions = np.zeros((length, act_dim), dtype=np.float32)
        actions[:switch, 0] = 0.8
        actions[switch:, 1 % act_dim] = 0.8
        actions += rng.normal(0, 0.05, actions.shape).astype(np.float32)
        actions = np.clip(actions, -1, 1)
        pos = np.cumsum(0.05 * actions[:, :2], axis=0) - 0.05 * actions[:, :2] + rng.uniform(0, 0.2, 2)
        obs = np.concatenate([pos, np.full((length, 2), 0.8)], axis=1).astype(np.float32)
        frames = None
        if images:
            # frame t is filled with the value t (mod 256): frame-stacking tests read the step back
            frames = np.broadcast_to(
                (np.arange(length) % 256).astype(np.uint8)[:, None, None, None], (length, image_size, image_size, 3)
            ).copy()
        trajectories.append(
            Trajectory(
                observations=obs,
                actions=actions,
                rewards=np.zeros(length, dtype=np.float32),
                images=frames,
                language=f"task {i % 2}" if language else None,
                name=f"demo_{i}",
            )
        )
    return TrajectoryDataset(
        trajectories,
        env_id="PointGoal-v0",
        action_low=-np.ones(act_dim, dtype=np.float32),
        action_high=np.ones(act_dim, dtype=np.float32),
        source="generated",
    )


def extract(dataset: TrajectoryDataset, n_skills: int = 2):
    """Real phase-1 extraction on the action embedder (no weights needed)."""
    from sb3_extract.offline import ClusterConfig, embed_dataset, extract_skills, make_embedder

    embeddings = embed_dataset(dataset, make_embedder("action"), progress=False)
    return extract_skills(embeddings, ClusterConfig(n_skills=n_skills, smoothing_window=3, n_init=1))


#: small pretraining settings in the flat form of YAML files and flags (architecture fields beside the others)
TINY = dict(
    hidden_dim=16,
    prior_hidden_dim=16,
    prior_layers=2,
    image_features_dim=16,
    z_dim=2,
    max_len=8,
    batch_size=8,
    progress_bar=False,
    tensorboard=False,
)

#: the optimisation part of :data:`TINY` (what fine-tuning takes)
TINY_TRAINING = {k: TINY[k] for k in ("batch_size", "progress_bar", "tensorboard")}


def tiny_config(**overrides):
    """A :class:`PretrainConfig` of the :data:`TINY` sizes; ``overrides`` in the same flat form (e.g. ``z_dim=3``)."""
    from sb3_extract.offline.pretrain import PretrainConfig

    return PretrainConfig.from_dict({**TINY, **overrides})
