"""Small torch modules shared by the skill model, the priors and the RL policies.

Observations are described by a JSON-able *observation spec* so that a saved skill library knows what its
priors expect without pickling a Gymnasium space::

    {"type": "vector", "shape": [59]}
    {"type": "image", "shape": [12, 64, 64]}          # channels first, uint8 0..255, frames stacked on C
    {"type": "dict", "keys": {"image": {...}, "state": {...}, "language": {"type": "vector", "shape": [384]}}}
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

ObsSpec = dict[str, Any]
TensorObs = th.Tensor | dict[str, th.Tensor]


def mlp(
    in_dim: int, out_dim: int, hidden_dim: int = 128, n_layers: int = 4, activation: type[nn.Module] = nn.ReLU
) -> nn.Sequential:
    """Multi-layer perceptron with ``n_layers`` linear layers (``n_layers - 1`` hidden layers of ``hidden_dim``)."""
    if n_layers < 1:
        raise ValueError(f"n_layers must be >= 1, got {n_layers}")
    dims = [in_dim] + [hidden_dim] * (n_layers - 1) + [out_dim]
    layers: list[nn.Module] = []
    for i in range(n_layers):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < n_layers - 1:
            layers.append(activation())
    return nn.Sequential(*layers)


def obs_spec_from_space(space: spaces.Space) -> ObsSpec:
    """Describe a Gymnasium observation space as an observation spec (see module docstring)."""
    if isinstance(space, spaces.Dict):
        return {"type": "dict", "keys": {key: obs_spec_from_space(sub) for key, sub in space.spaces.items()}}
    if isinstance(space, spaces.Box):
        if len(space.shape) == 3 and space.dtype == np.uint8:
            if space.shape[0] > space.shape[-1]:
                raise ValueError(
                    f"Image observations must be channels-first (C, H, W); got shape {space.shape}. "
                    "Wrap the env with a channels-first image wrapper (e.g. sb3_extract.envs.pixels)."
                )
            return {"type": "image", "shape": list(space.shape)}
        if len(space.shape) != 1:
            raise ValueError(f"Vector observations must be 1-D, got shape {space.shape}; flatten them first.")
        return {"type": "vector", "shape": list(space.shape)}
    raise ValueError(f"Unsupported observation space {space}: use a Box (vector or uint8 image) or a Dict of those.")


def check_obs_spec(spec: ObsSpec, space: spaces.Space) -> None:
    """Raise a ``ValueError`` naming the difference if ``space`` does not match the library's ``spec``."""
    try:
        actual = obs_spec_from_space(space)
    except ValueError as error:
        raise ValueError(f"Observation space does not match the skill library: {error}") from error
    if actual != spec:
        raise ValueError(
            f"Observation space does not match the skill library: the library's priors expect {spec}, "
            f"the env gives {actual}. Use the env (and observation wrappers) the library was trained on."
        )


class ConvEncoder(nn.Module):
    """Small conv net for (stacked) channels-first uint8 frames, as in the reference priors (64x64 input)."""

    def __init__(self, shape: list[int] | tuple[int, ...], features_dim: int = 128) -> None:
        super().__init__()
        channels, height, width = shape
        self.convs = nn.Sequential(
            nn.Conv2d(channels, 32, kernel_size=4, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 64, kernel_size=4, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(64, 64, kernel_size=4, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with th.no_grad():
            n_flat = self.convs(th.zeros(1, channels, height, width)).shape[1]
        self.linear = nn.Sequential(nn.Linear(n_flat, features_dim), nn.ReLU())
        self.out_dim = features_dim

    def forward(self, images: th.Tensor) -> th.Tensor:
        # uint8 frames are scaled here so that every caller can pass raw observations
        return self.linear(self.convs(images.float() / 255.0))


class ObsEncoder(nn.Module):
    """Turns a raw observation (tensor, or dict of tensors) of the given spec into a flat feature vector.

    :param spec: observation spec (see module docstring)
    :param image_features_dim: output size of each conv encoder
    """

    def __init__(self, spec: ObsSpec, image_features_dim: int = 128) -> None:
        super().__init__()
        self.spec = spec
        kind = spec.get("type")
        if kind == "vector":
            self.out_dim = int(np.prod(spec["shape"]))
            self.conv = None
        elif kind == "image":
            self.conv = ConvEncoder(spec["shape"], image_features_dim)
            self.out_dim = self.conv.out_dim
        elif kind == "dict":
            self.conv = None
            self.children_encoders = nn.ModuleDict(
                {key: ObsEncoder(sub, image_features_dim) for key, sub in sorted(spec["keys"].items())}
            )
            self.out_dim = 0
            for encoder in self.children_encoders.values():
                self.out_dim += int(encoder.out_dim)  # type: ignore[arg-type]
        else:
            raise ValueError(f"Unknown observation spec type {kind!r}: expected 'vector', 'image' or 'dict'")

    def forward(self, obs: TensorObs) -> th.Tensor:
        kind = self.spec["type"]
        if kind == "dict":
            if not isinstance(obs, dict):
                raise ValueError(f"Expected a dict observation with keys {sorted(self.children_encoders)}")
            return th.cat([enc(obs[key]) for key, enc in self.children_encoders.items()], dim=-1)
        assert isinstance(obs, th.Tensor)
        if kind == "image":
            assert self.conv is not None
            return self.conv(obs)
        return obs.float().reshape(obs.shape[0], -1)


def first_observation(obs: TensorObs, index: th.Tensor | slice) -> TensorObs:
    """Index a (possibly dict) batch of observations."""
    if isinstance(obs, dict):
        return {key: value[index] for key, value in obs.items()}
    return obs[index]


def obs_batch_size(obs: TensorObs) -> int:
    if isinstance(obs, dict):
        return next(iter(obs.values())).shape[0]
    return obs.shape[0]
