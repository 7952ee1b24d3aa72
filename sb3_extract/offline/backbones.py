"""Image backbones for skill extraction: R3M's ResNet (written here, no torchvision) and CLIP (through open_clip), each
wrapped as an embedder of ``(N, H, W, 3)`` uint8 frames (the interface of :mod:`sb3_extract.offline.embed`).

The ResNet's parameter names follow torchvision's, so R3M's released checkpoints (``ckpt['r3m']`` with a
``module.convnet.`` prefix) load into it unchanged.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from sb3_extract.atomic import atomic_file

__all__ = ["CLIPEmbedder", "R3MEmbedder", "ResNet", "load_r3m_state_dict", "resnet", "save_r3m_checkpoint"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


def _resolve_device(device: str | torch.device) -> torch.device:
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


# --------------------------------------------------------------------------------------------------------------
# ResNet (torchvision's parameter names) and R3M
# --------------------------------------------------------------------------------------------------------------


def _conv3x3(in_planes: int, planes: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(in_planes, planes, kernel_size=3, stride=stride, padding=1, bias=False)


def _conv1x1(in_planes: int, planes: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(in_planes, planes, kernel_size=1, stride=stride, bias=False)


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with a residual connection (ResNet-18/34)."""

    expansion = 1

    def __init__(self, in_planes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None) -> None:
        super().__init__()
        self.conv1 = _conv3x3(in_planes, planes, stride)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = _conv3x3(planes, planes)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 (strided, "ResNet v1.5" as in torchvision) -> 1x1 with a residual connection (ResNet-50+)."""

    expansion = 4

    def __init__(self, in_planes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None) -> None:
        super().__init__()
        self.conv1 = _conv1x1(in_planes, planes)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = _conv3x3(planes, planes, stride)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = _conv1x1(planes, planes * self.expansion)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


class ResNet(nn.Module):
    """ResNet trunk with ``fc = Identity`` (R3M's ``convnet``): ``(N, 3, H, W)`` normalised -> ``(N, 512 * expansion)``.

    :param block: :class:`BasicBlock` or :class:`Bottleneck`
    :param layers: blocks per stage, e.g. ``(3, 4, 6, 3)``
    """

    def __init__(self, block: type[BasicBlock] | type[Bottleneck], layers: Sequence[int]) -> None:
        super().__init__()
        self.block_type = block.__name__
        self.layers_config = tuple(int(n) for n in layers)
        self.in_planes = 64
        self.conv1 = nn.Conv2d(3, 64, kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._make_layer(block, 64, layers[0])
        self.layer2 = self._make_layer(block, 128, layers[1], stride=2)
        self.layer3 = self._make_layer(block, 256, layers[2], stride=2)
        self.layer4 = self._make_layer(block, 512, layers[3], stride=2)
        self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
        self.fc = nn.Identity()
        self.out_dim = 512 * block.expansion

    def _make_layer(
        self, block: type[BasicBlock] | type[Bottleneck], planes: int, n_blocks: int, stride: int = 1
    ) -> nn.Sequential:
        downsample = None
        if stride != 1 or self.in_planes != planes * block.expansion:
            downsample = nn.Sequential(
                _conv1x1(self.in_planes, planes * block.expansion, stride), nn.BatchNorm2d(planes * block.expansion)
            )
        blocks: list[nn.Module] = [block(self.in_planes, planes, stride, downsample)]
        self.in_planes = planes * block.expansion
        blocks += [block(self.in_planes, planes) for _ in range(1, n_blocks)]
        return nn.Sequential(*blocks)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.fc(torch.flatten(self.avgpool(x), 1))


_ARCHS: dict[str, tuple[type[BasicBlock] | type[Bottleneck], tuple[int, ...]]] = {
    "resnet18": (BasicBlock, (2, 2, 2, 2)),
    "resnet34": (BasicBlock, (3, 4, 6, 3)),
    "resnet50": (Bottleneck, (3, 4, 6, 3)),
    "resnet101": (Bottleneck, (3, 4, 23, 3)),
}


def resnet(arch: str = "resnet50") -> ResNet:
    """A randomly initialised ResNet trunk (``resnet18``, ``resnet34``, ``resnet50`` or ``resnet101``)."""
    if arch not in _ARCHS:
        raise ValueError(f"Unknown ResNet architecture {arch!r}; choose from {sorted(_ARCHS)}")
    block, layers = _ARCHS[arch]
    return ResNet(block, layers)


def _infer_arch(state_dict: dict[str, torch.Tensor]) -> str:
    block = Bottleneck if "layer1.0.conv3.weight" in state_dict else BasicBlock
    layers = []
    for stage in range(1, 5):
        ids = {int(k.split(".")[1]) for k in state_dict if k.startswith(f"layer{stage}.")}
        layers.append(max(ids) + 1 if ids else 0)
    for name, (b, lay) in _ARCHS.items():
        if b is block and tuple(layers) == lay:
            return name
    raise ValueError(f"Checkpoint is not a known ResNet: {block.__name__} blocks per stage {layers}.")


class _ImageEmbedder(ABC):
    """Shared batching for image encoders: ``(N, H, W, 3)`` or ``(H, W, 3)`` uint8 in 0..255 -> ``(N, D)``."""

    name = "image"
    input_key = "images"
    dim: int
    device: torch.device
    batch_size: int

    def _to_tensor(self, frames: Any) -> torch.Tensor:
        if isinstance(frames, torch.Tensor):
            batch = frames
        else:
            array = np.asarray(frames)
            if array.dtype not in (np.uint8, np.float32, np.float64):
                raise ValueError(f"{self.name} embedder expects uint8 frames in 0..255, got dtype {array.dtype}")
            batch = torch.from_numpy(np.ascontiguousarray(array))
        if batch.ndim == 3:
            batch = batch[None]
        if batch.ndim != 4 or batch.shape[-1] != 3:
            raise ValueError(f"{self.name} embedder expects frames of shape (N, H, W, 3), got {tuple(batch.shape)}")
        # (N, H, W, 3) -> (N, 3, H, W) float in 0..255 on the device; the normalisation happens in _encode
        return batch.to(self.device, non_blocking=True).permute(0, 3, 1, 2).float()

    @abstractmethod
    def _encode(self, batch: torch.Tensor) -> torch.Tensor:
        """Features of a (N, 3, H, W) float batch in 0..255 (each model does its own normalisation)."""

    def embed(self, frames_or_batch: Any) -> np.ndarray:
        """Embed frames in chunks of ``batch_size``.

        :param frames_or_batch: ``(N, H, W, 3)`` (or one ``(H, W, 3)`` frame), uint8 in 0..255
        :return: ``(N, dim)`` float32
        """
        frames = frames_or_batch
        if np.ndim(frames) == 3:  # one frame
            frames = frames[None] if isinstance(frames, torch.Tensor) else np.asarray(frames)[None]
        n = len(frames)
        out = np.empty((n, self.dim), dtype=np.float32)
        with torch.no_grad():
            for a in range(0, n, self.batch_size):
                chunk = self._to_tensor(frames[a : a + self.batch_size])
                out[a : a + len(chunk)] = self._encode(chunk).float().cpu().numpy()
        return out


class R3MEmbedder(_ImageEmbedder):
    """R3M (Nair et al. 2022) visual encoder from a local checkpoint in R3M's own format.

    ``emb = convnet(normalise(x / 255))`` with ImageNet mean/std, ``x`` the frame in 0..255; 2048-d for ResNet-50,
    512-d for ResNet-18/34. Like R3M's own ``forward`` with its default ``obs_shape``, frames are not resized
    unless ``image_size`` is given.

    :param checkpoint: path of R3M's ``model.pt`` (``torch.load(...)['r3m']`` with ``module.convnet.*`` keys)
    :param arch: ``resnet18``/``resnet34``/``resnet50``; default: inferred from the checkpoint
    :param device: ``'auto'``, ``'cpu'``, ``'cuda'``...
    :param batch_size: frames per forward pass
    :param image_size: resize frames to this square size first (bilinear), e.g. 224; ``None`` keeps them
    """

    name = "r3m"

    def __init__(
        self,
        checkpoint: str | Path,
        arch: str | None = None,
        device: str | torch.device = "auto",
        batch_size: int = 64,
        image_size: int | None = None,
    ) -> None:
        self.checkpoint = Path(checkpoint).expanduser()
        state_dict = load_r3m_state_dict(self.checkpoint)
        inferred = _infer_arch(state_dict)
        if arch is not None and arch != inferred:
            raise ValueError(f"{self.checkpoint} holds a {inferred} but arch={arch!r} was asked for.")
        self.arch = inferred
        self.device = _resolve_device(device)
        self.batch_size = int(batch_size)
        self.image_size = image_size
        self.convnet = resnet(inferred)
        try:
            missing, unexpected = self.convnet.load_state_dict(state_dict, strict=False)
        except RuntimeError as exc:  # shape mismatches raise even with strict=False
            raise ValueError(f"{self.checkpoint} does not match a torchvision-style {inferred}: {exc}") from exc
        if missing or unexpected:
            raise ValueError(
                f"{self.checkpoint} does not match a torchvision-style {inferred}: missing {missing[:5]}, "
                f"unexpected {unexpected[:5]}."
            )
        self.convnet.eval().to(self.device)
        self.dim = self.convnet.out_dim
        # (x / 255 - mean) / std  ==  (x - 255 mean) / (255 std), one fused affine op
        self._shift = torch.tensor(IMAGENET_MEAN, device=self.device).view(1, 3, 1, 1) * 255.0
        self._scale = 1.0 / (torch.tensor(IMAGENET_STD, device=self.device).view(1, 3, 1, 1) * 255.0)

    def config(self) -> dict[str, Any]:
        stat = self.checkpoint.stat()
        return {
            "name": self.name,
            "arch": self.arch,
            "checkpoint": str(self.checkpoint.resolve()),
            "checkpoint_size": stat.st_size,
            "checkpoint_mtime_ns": stat.st_mtime_ns,
            "image_size": self.image_size,
        }

    def spec(self) -> dict[str, Any]:
        """``{'name', 'kwargs'}`` for :func:`make_embedder` (the device is left to the caller)."""
        kwargs = {"checkpoint": str(self.checkpoint), "arch": self.arch, "image_size": self.image_size}
        return {"name": self.name, "kwargs": kwargs}

    def preprocess(self, batch: torch.Tensor) -> torch.Tensor:
        """``(N, 3, H, W)`` float 0..255 -> ImageNet-normalised input of the convnet."""
        if self.image_size is not None and batch.shape[-2:] != (self.image_size, self.image_size):
            batch = F.interpolate(batch, size=(self.image_size, self.image_size), mode="bilinear", align_corners=False)
        return (batch - self._shift) * self._scale

    def _encode(self, batch: torch.Tensor) -> torch.Tensor:
        return self.convnet(self.preprocess(batch))


def load_r3m_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """Read the convnet weights of an R3M checkpoint (``ckpt['r3m']['module.convnet.*']``) with ``weights_only=True``.

    :raises FileNotFoundError: when the file is absent (with where to get it)
    :raises ValueError: when the file is not in R3M's format
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(
            f"R3M checkpoint not found: {path}. Get the released weights on a machine with internet (R3M's "
            "`r3m.load_r3m('resnet50')` saves them to ~/.r3m/r3m_50/model.pt; links in "
            "https://github.com/facebookresearch/r3m) and pass that file as checkpoint=..."
        )
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle errors come in several types
        raise ValueError(f"{path} could not be read as a weights-only torch checkpoint: {exc}") from exc
    if not isinstance(ckpt, dict) or "r3m" not in ckpt:
        keys = sorted(ckpt)[:10] if isinstance(ckpt, dict) else type(ckpt).__name__
        raise ValueError(f"{path} is not an R3M checkpoint: expected a dict with key 'r3m', got {keys}.")
    full = ckpt["r3m"]
    for prefix in ("module.convnet.", "convnet."):
        state = {k[len(prefix) :]: v for k, v in full.items() if k.startswith(prefix)}
        if state:
            return state
    raise ValueError(f"{path}: ckpt['r3m'] has no 'module.convnet.*' weights (first keys: {sorted(full)[:5]}).")


def save_r3m_checkpoint(convnet: ResNet, path: str | Path) -> Path:
    """Write ``convnet`` in R3M's checkpoint format (``{'r3m': {'module.convnet.<name>': tensor}}``), atomically."""
    path = Path(path)
    state = {"module.convnet." + k: v for k, v in convnet.state_dict().items()}
    with atomic_file(path) as handle:
        torch.save({"r3m": state}, handle)
    return path


# --------------------------------------------------------------------------------------------------------------
# CLIP (open_clip)
# --------------------------------------------------------------------------------------------------------------


def _import_open_clip() -> Any:
    try:
        import open_clip
    except ImportError as exc:
        raise ImportError(
            "The 'clip' embedder needs open_clip: pip install 'sb3-extract[clip]' (open_clip_torch). open_clip "
            "imports torchvision, so it needs a torch + torchvision pair that import together (see DESIGN.md); "
            "the 'r3m', 'state', 'proprio' and 'action' embedders work without it."
        ) from exc
    return open_clip


def _looks_like_path(pretrained: str) -> bool:
    return os.sep in pretrained or pretrained.endswith((".pt", ".pth", ".bin", ".safetensors"))


class CLIPEmbedder(_ImageEmbedder):
    """CLIP image encoder via open_clip.

    Frames are resized (bicubic, shorter side) and centre-cropped to the model's input size and normalised with
    the model's mean/std in torch, batched on the device (no PIL round trip).

    :param model_name: open_clip architecture, e.g. ``'ViT-B-32'``
    :param pretrained: open_clip pretrained tag (e.g. ``'openai'``; downloads where possible) or a local weights file
    :param device: ``'auto'``, ``'cpu'``, ``'cuda'``...
    :param batch_size: frames per forward pass
    :param normalize: L2-normalise the image features (as CLIP compares them by cosine similarity)
    """

    name = "clip"

    def __init__(
        self,
        model_name: str = "ViT-B-32",
        pretrained: str | Path = "openai",
        device: str | torch.device = "auto",
        batch_size: int = 64,
        normalize: bool = True,
    ) -> None:
        pretrained = str(pretrained)
        if _looks_like_path(pretrained) and not Path(pretrained).expanduser().is_file():
            raise FileNotFoundError(
                f"CLIP weights file not found: {pretrained}. Download the open_clip checkpoint for {model_name!r} on a "
                "machine with internet (e.g. from the Hugging Face hub entry listed by "
                "`open_clip.list_pretrained()`) and pass its path, or pass a pretrained tag such as 'openai'."
            )
        open_clip = _import_open_clip()
        self.model_name = model_name
        self.pretrained = str(Path(pretrained).expanduser()) if _looks_like_path(pretrained) else pretrained
        self.device = _resolve_device(device)
        self.batch_size = int(batch_size)
        self.normalize = normalize
        try:
            model = open_clip.create_model(model_name, pretrained=self.pretrained, device=self.device)
        except (RuntimeError, OSError) as exc:
            raise RuntimeError(
                f"open_clip could not load {model_name!r} with pretrained={self.pretrained!r} ({exc}). Without internet, "
                "pass the path of a local weights file as pretrained=..."
            ) from exc
        self.model = model.eval()
        visual = self.model.visual
        size = getattr(visual, "image_size", 224)
        self.image_size = (size, size) if isinstance(size, int) else tuple(size)
        self.dim = int(visual.output_dim)
        cfg = getattr(visual, "preprocess_cfg", {}) or {}
        mean, std = cfg.get("mean", CLIP_MEAN), cfg.get("std", CLIP_STD)
        self._shift = torch.tensor(mean, device=self.device).view(1, 3, 1, 1) * 255.0
        self._scale = 1.0 / (torch.tensor(std, device=self.device).view(1, 3, 1, 1) * 255.0)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "model": self.model_name, "pretrained": self.pretrained, "normalize": self.normalize}

    def spec(self) -> dict[str, Any]:
        """``{'name', 'kwargs'}`` for :func:`make_embedder` (the device is left to the caller)."""
        kwargs = {"model_name": self.model_name, "pretrained": self.pretrained, "normalize": self.normalize}
        return {"name": self.name, "kwargs": kwargs}

    def preprocess(self, batch: torch.Tensor) -> torch.Tensor:
        """``(N, 3, H, W)`` float 0..255 -> resized, centre-cropped, normalised model input."""
        h, w = batch.shape[-2:]
        th, tw = self.image_size
        scale = max(th / h, tw / w)
        nh, nw = max(th, round(h * scale)), max(tw, round(w * scale))
        if (nh, nw) != (h, w):
            batch = F.interpolate(batch, size=(nh, nw), mode="bicubic", align_corners=False, antialias=True)
        top, left = (nh - th) // 2, (nw - tw) // 2
        batch = batch[..., top : top + th, left : left + tw].clamp(0.0, 255.0)
        return (batch - self._shift) * self._scale

    def _encode(self, batch: torch.Tensor) -> torch.Tensor:
        features = self.model.encode_image(self.preprocess(batch))
        return F.normalize(features, dim=-1) if self.normalize else features
