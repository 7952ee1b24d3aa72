"""The skill model's training loop, shared by pretraining and fine-tuning: AdamW on padded, masked windows
(:mod:`sb3_extract.offline.segments`), validation, early stopping on a validation metric, tensorboard scalars and
resumable checkpoints (:mod:`sb3_extract.offline.checkpoints`).

Interrupted runs resume from the last checkpoint with ``resume=True``: model, optimizer, step counter and the
torch RNG state are restored and the window offsets and shuffling of epoch ``e`` depend only on ``(seed, e)``,
so a resumed run continues exactly as the uninterrupted one would have (on the same device).

A ``validator`` adds a validation of the user's own, e.g. how often the skills complete their subtasks when run in the
environment: ``validator(model) -> {name: value}`` every ``validate_every`` epochs (and after the last), logged as
``val/<name>``, and ``best_metric="val/<name>"`` then keeps the epoch where it was lowest. It runs in eval mode, under
``no_grad`` and on a forked torch RNG, so a validated run trains exactly as an unvalidated one.

The loop also runs unchanged under ``torchrun`` (``WORLD_SIZE > 1``): each rank trains on its
``DistributedSampler`` share inside ``DistributedDataParallel`` (NCCL on GPUs, gloo on CPUs; ``batch_size`` is per
rank); only rank 0 writes checkpoints and logs. See ``docs/scaling.md`` for the commands, one node or several.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import logging
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import torch.distributed as dist
from torch import nn
from torch.utils.data import BatchSampler, DataLoader, DistributedSampler

from sb3_extract.offline.checkpoints import (
    CHECKPOINT_DIR,
    CHECKPOINT_FORMAT,
    load_latest_checkpoint,
    save_checkpoint,
    without_defaults,
    write_json,
)
from sb3_extract.offline.segments import SkillWindows, batch_to
from sb3_extract.skill_model import SkillModel

logger = logging.getLogger(__name__)

#: :class:`TrainConfig` fields added after its stored form was fixed, with their defaults (left out of
#: :meth:`TrainConfig.to_dict` at those values)
TRAIN_FIELDS_ADDED_LATER: dict[str, Any] = {"ema_decay": None}

__all__ = ["TrainConfig", "TrainResult", "Validator", "split_segments", "train_skill_model", "trainable_copy"]

#: A validation of the user's own: ``validator(model) -> {name: value}``, logged as ``val/<name>`` (lower is better
#: where ``TrainConfig.best_metric`` names one).
Validator = Callable[[SkillModel], Mapping[str, float]]


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings shared by pretraining and fine-tuning."""

    epochs: int = 100
    """Number of passes over the skill segments (one window per segment per epoch)."""
    max_steps: int | None = None
    """Stop after this many gradient steps in total (None: run all epochs); the epoch it ends in counts as finished."""
    batch_size: int = 128
    """Windows per gradient step (per process under DDP)."""
    lr: float = 1e-3
    """AdamW learning rate."""
    weight_decay: float = 0.01
    """AdamW weight decay."""
    max_grad_norm: float | None = None
    """Clip the global gradient norm to this value (None: no clipping)."""
    val_fraction: float = 0.1
    """Fraction of trajectories held out for validation (split by trajectory; 0 disables validation)."""
    seed: int = 0
    """Seed of initialisation, split, window offsets, shuffling and the VAE noise."""
    checkpoint_interval: int = 1
    """Write a checkpoint every this many epochs (and after the last one); 1 loses no finished epoch."""
    keep_checkpoints: int = 2
    """Number of most recent checkpoints kept on disk."""
    device: str = "auto"
    """Torch device ('auto', 'cpu', 'cuda', 'cuda:1'...); under torchrun each rank uses cuda:LOCAL_RANK."""
    num_workers: int = 0
    """DataLoader worker processes building batches (0: in the main process)."""
    tensorboard: bool = True
    """Write tensorboard scalars to <out_dir>/tensorboard."""
    progress_bar: bool = True
    """Show a tqdm progress bar."""
    log_interval: int = 10
    """Log step-level training scalars every this many gradient steps."""
    best_metric: str | None = "val/rollout_recon"
    """Validation metric (lower is better) whose best epoch gives the final model (None: the last epoch's model).
    The default is the open-loop reconstruction error of held-out windows, decoded free-running from the encoder's
    mean, i.e. what the skills execute (:meth:`~sb3_extract.skill_model.SkillModel.rollout_error`)."""
    patience: int | None = None
    """Stop when ``best_metric`` has not improved for this many epochs (None: run all epochs / ``max_steps``)."""
    ema_decay: float | None = None
    """Keep an exponential moving average of the weights, ``w_ema <- d w_ema + (1 - d) w`` after every gradient step
    (``d`` = this value; the first step copies ``w``), and validate, pick the best epoch and save that average instead
    of the raw weights: it smooths the step-to-step noise of SGD out of what the skills execute. None: the raw
    weights (the authors'). On the kitchen, 0.999 reached the raw run's best replay sooner (7.7k steps instead of 12k)
    and replayed as well, not better (``docs/benchmarks.md``, item 20)."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "checkpoint_interval", "keep_checkpoints", "log_interval"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{type(self).__name__}.{name} must be >= 1, got {getattr(self, name)}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 or None, got {self.max_steps}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.lr <= 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if self.num_workers < 0:
            raise ValueError(f"num_workers must be >= 0, got {self.num_workers}")
        if self.best_metric is not None and not self.best_metric.startswith("val/"):
            raise ValueError(f"best_metric must be a validation metric 'val/<name>' or None, got {self.best_metric!r}")
        if self.ema_decay is not None and not 0.0 < self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in (0, 1) or None, got {self.ema_decay}")
        if self.patience is not None and (self.patience < 1 or self.best_metric is None):
            raise ValueError(f"patience must be >= 1 and needs a best_metric, got {self.patience} / {self.best_metric}")

    def to_dict(self) -> dict[str, Any]:
        """Every field, except those added later (:data:`TRAIN_FIELDS_ADDED_LATER`) at their defaults: an unchanged
        config keeps its stored form, and the cache keys and checkpoint fingerprints made from it."""
        return without_defaults(dataclasses.asdict(self), TRAIN_FIELDS_ADDED_LATER)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"Unknown {cls.__name__} keys {unknown}; known keys are {sorted(known)}")
        return cls(**data)


@dataclass
class TrainResult:
    """What :func:`train_skill_model` returns (on every rank).

    :param history: one dict per finished epoch: ``epoch``, ``step``, ``train/<loss>``, ``val/<loss>``, ``samples_per_s``
    :param epochs: number of finished epochs
    :param steps: number of gradient steps taken
    :param resumed_from: the epoch count loaded from a checkpoint (0 for a fresh run)
    :param samples_per_s: training windows per second over the epochs run in this call
    :param best_epoch: the epoch (1-based) whose model was kept under ``best_metric`` (None: the last epoch's)
    :param best_value: its ``best_metric`` value
    :param seconds: wall time of the epochs run in this call (training and validation)
    """

    history: list[dict[str, float]]
    epochs: int
    steps: int
    resumed_from: int
    samples_per_s: float
    best_epoch: int | None = None
    best_value: float | None = None
    seconds: float = 0.0


# ------------------------------------------------------------------------------------------------ distributed helpers
def _dist_info() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment (0, 1, 0 when run as one process)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0"))


def _setup_distributed(device_name: str) -> tuple[int, int, th.device]:
    rank, world, local_rank = _dist_info()
    use_cuda = th.cuda.is_available() and device_name in ("auto", "cuda")
    if world > 1:
        if not dist.is_initialized():
            dist.init_process_group(backend="nccl" if use_cuda else "gloo")
        device = th.device(f"cuda:{local_rank}") if use_cuda else th.device("cpu")
        if use_cuda:
            th.cuda.set_device(device)
    elif device_name == "auto":
        device = th.device("cuda" if th.cuda.is_available() else "cpu")
    else:
        device = th.device(device_name)
    return rank, world, device


class _LossModule(nn.Module):
    """Routes ``SkillModel.loss`` through ``forward`` so that DDP's gradient hooks see the call."""

    def __init__(self, model: SkillModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, batch: dict[str, Any]) -> dict[str, th.Tensor]:
        return self.model.loss(batch)


# ------------------------------------------------------------------------------------------------ splits and loaders
def split_segments(segments: np.ndarray, n_trajectories: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Split segments by trajectory: a seeded ``val_fraction`` of the trajectories (at least one, never all) is held out.

    :return: train and validation segment arrays (validation may be empty)
    """
    used = np.unique(segments[:, 0])
    n_val = int(round(val_fraction * len(used)))
    if val_fraction > 0 and len(used) >= 2:
        n_val = min(max(n_val, 1), len(used) - 1)
    else:
        n_val = 0
        if val_fraction > 0:
            logger.warning("Only %d trajectory has segments: no validation split.", len(used))
    del n_trajectories
    rng = np.random.default_rng([seed, 7])
    val_traj = rng.permutation(used)[:n_val]
    is_val = np.isin(segments[:, 0], val_traj)
    return segments[~is_val], segments[is_val]


def _loader(
    windows: SkillWindows,
    batch_size: int,
    shuffle: bool,
    seed: int,
    rank: int,
    world: int,
    num_workers: int,
    pin_memory: bool = False,
) -> tuple[DataLoader, DistributedSampler]:
    # DistributedSampler also serves one process (num_replicas=1) and makes shuffling depend only on (seed, epoch)
    sampler: DistributedSampler = DistributedSampler(
        windows, num_replicas=world, rank=rank, shuffle=shuffle, seed=seed, drop_last=False
    )
    batches = BatchSampler(sampler, batch_size=batch_size, drop_last=False)
    # the dataset builds whole batches itself (batch_size=None: no per-sample collate)
    loader = DataLoader(windows, sampler=batches, batch_size=None, num_workers=num_workers, pin_memory=pin_memory)
    return loader, sampler


def _mean_losses(sums: dict[str, Any], count: float, device: th.device, world: int) -> dict[str, float]:
    keys = sorted(sums)
    parts = [th.as_tensor(sums[k], dtype=th.float64, device=device).reshape(1) for k in keys]
    values = th.cat(parts + [th.tensor([count], dtype=th.float64, device=device)])
    if world > 1:
        dist.all_reduce(values)
    total = max(values[-1].item(), 1.0)
    return {k: values[i].item() / total for i, k in enumerate(keys)}


@th.no_grad()
def evaluate(model: SkillModel, loader: DataLoader, device: th.device, world: int, seed: int) -> dict[str, float]:
    """Mean validation losses and ``rollout_recon`` (:meth:`SkillModel.rollout_error`, the error of the skills as
    executed); the VAE noise uses a fixed seed and leaves the training RNG stream untouched. Runs in eval mode (no
    ``decoder_obs_noise``); the training loop sets train mode again at each epoch's start."""
    model.eval()
    sums: dict[str, Any] = {}
    count = 0.0
    devices = [device] if device.type == "cuda" else []
    with th.random.fork_rng(devices=devices):
        th.manual_seed(seed)
        for batch in loader:
            batch = batch_to(batch, device)
            size = float(batch["skill"].shape[0])
            for key, value in model.loss(batch).items():
                sums[key] = sums.get(key, 0.0) + value * size
            sums["rollout_recon"] = sums.get("rollout_recon", 0.0) + model.rollout_error(batch) * size
            count += size
    return _mean_losses(sums, count, device, world)


def _run_validator(validator: Validator, model: SkillModel, rank: int, world: int) -> dict[str, float]:
    """``val/<name>`` metrics of ``validator(model)``, computed on rank 0 (and sent to the others)."""
    result: list[Any] = [None]
    if rank == 0:
        model.eval()
        with th.no_grad(), th.random.fork_rng(devices=[]):
            values = validator(model)
        if not isinstance(values, Mapping) or not values:
            raise TypeError(f"validator must return a non-empty mapping of metric names to numbers, got {values!r}")
        result[0] = {f"val/{name}": float(value) for name, value in values.items()}
    if world > 1:
        dist.broadcast_object_list(result, src=0)
    return result[0]


class _BestModel:
    """The weights of the epoch with the lowest ``metric`` seen so far (kept on the CPU, saved with checkpoints)."""

    def __init__(self, metric: str | None) -> None:
        self.metric = metric
        self.value: float | None = None
        self.epoch: int | None = None
        self.weights: dict[str, th.Tensor] | None = None

    def update(self, epoch: int, metrics: dict[str, float], model: nn.Module, complete: bool = True) -> None:
        """``complete``: every metric was computed this epoch (False: a validator that did not run this epoch)."""
        if self.metric is None:
            return
        if self.metric not in metrics:
            if not complete:
                return
            available = sorted(k for k in metrics if k.startswith("val/"))
            raise ValueError(f"best_metric {self.metric!r} is not a validation metric; available: {available}")
        value = float(metrics[self.metric])
        if self.value is None or value < self.value:
            self.value, self.epoch = value, epoch
            self.weights = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}

    def epochs_since(self, epoch: int) -> int:
        return 0 if self.epoch is None else epoch - self.epoch

    def state(self) -> dict[str, Any] | None:
        return None if self.metric is None else {"value": self.value, "epoch": self.epoch, "weights": self.weights}

    def load(self, state: dict[str, Any] | None) -> None:
        if self.metric is not None and state is not None:
            self.value, self.epoch, self.weights = state["value"], state["epoch"], state["weights"]

    def restore(self, model: nn.Module) -> None:
        """Load the best weights into ``model`` (nothing to do without a metric or before the first epoch)."""
        if self.weights is not None:
            model.load_state_dict(self.weights)


# ------------------------------------------------------------------------------------------------ the loop
def train_skill_model(
    model: SkillModel,
    train_windows: SkillWindows,
    val_windows: SkillWindows | None,
    config: TrainConfig,
    out_dir: str | os.PathLike,
    fingerprint: str,
    resume: bool = False,
    callback: Callable[[int, dict[str, float]], None] | None = None,
    desc: str = "pretrain",
    validator: Validator | None = None,
    validate_every: int = 1,
) -> TrainResult:
    """Train ``model`` in place on skill windows with AdamW, with validation, logging and checkpoints.

    :param model: the skill model (its parameters must require gradients)
    :param train_windows: training windows (offsets redrawn every epoch)
    :param val_windows: validation windows (fixed offsets), or None
    :param config: optimisation settings
    :param out_dir: run folder (``checkpoints/``, ``tensorboard/``, ``history.json``)
    :param fingerprint: identity of data + settings (see :func:`run_fingerprint`); a checkpoint of another run raises
    :param resume: continue from the latest checkpoint in ``out_dir`` if there is one
    :param callback: called as ``callback(epoch, metrics)`` after each finished (and checkpointed) epoch
    :param desc: label of the progress bar
    :param validator: ``validator(model) -> {name: value}``, logged as ``val/<name>`` (see the module docstring)
    :param validate_every: run the validator every this many epochs, and after the last one
    :return: the training history and counters
    """
    if validate_every < 1:
        raise ValueError(f"validate_every must be >= 1 (epochs), got {validate_every}")
    out = Path(out_dir)
    rank, world, device = _setup_distributed(config.device)
    model.to(device)
    module: nn.Module = _LossModule(model)
    if world > 1:
        # a model without progress head training leaves that head's parameters without gradients
        ddp_kwargs: dict[str, Any] = {"find_unused_parameters": not model.config.use_progress}
        if device.type == "cuda":
            ddp_kwargs["device_ids"] = [device.index]
        module = nn.parallel.DistributedDataParallel(module, **ddp_kwargs)
    optimizer = th.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    ema = None
    if config.ema_decay is not None:
        ema = th.optim.swa_utils.AveragedModel(model, multi_avg_fn=th.optim.swa_utils.get_ema_multi_avg_fn(config.ema_decay))
    # what is validated, picked and saved: the average where there is one
    averaged: SkillModel = model if ema is None else ema.module

    start_epoch, step, history = 0, 0, []
    best = _BestModel(config.best_metric)
    stopped = False  # early stopping (patience) ended the run
    state = load_latest_checkpoint(out, fingerprint) if resume else None
    if state is not None:
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        if ema is not None:  # ema_decay is in the fingerprint: a checkpoint of this run holds the average
            ema.load_state_dict(state["ema"])
        start_epoch, step, history = int(state["epoch"]), int(state["step"]), list(state["history"])
        best.load(state.get("best"))
        stopped = bool(state.get("stopped", False))
        th.set_rng_state(state["torch_rng"])
        if device.type == "cuda" and state.get("cuda_rng"):
            th.cuda.set_rng_state(state["cuda_rng"], device)
    elif resume:
        logger.info("No checkpoint in %s: starting from scratch.", out / CHECKPOINT_DIR)
    resumed_from = start_epoch

    train_loader, train_sampler = _loader(
        train_windows, config.batch_size, True, config.seed, rank, world, config.num_workers, device.type == "cuda"
    )
    val_loader = None
    if config.best_metric is not None and validator is None and (val_windows is None or not len(val_windows)):
        logger.warning("No validation windows: best_metric %r is ignored, the last epoch's model is kept.", config.best_metric)
        best = _BestModel(None)
    if val_windows is not None and len(val_windows):
        val_windows.set_epoch(0)
        val_loader, _ = _loader(
            val_windows, config.batch_size, False, config.seed, rank, world, config.num_workers, device.type == "cuda"
        )

    writer = None
    if rank == 0 and config.tensorboard:
        from torch.utils.tensorboard import SummaryWriter

        # purge_step drops events logged after the checkpoint by an interrupted run
        writer = SummaryWriter(str(out / "tensorboard"), purge_step=step if resumed_from else None)
    from tqdm.auto import tqdm

    steps_per_epoch = len(train_loader)
    total_steps = (config.epochs - start_epoch) * steps_per_epoch
    if config.max_steps is not None:
        total_steps = max(0, min(total_steps, config.max_steps - step))
    bar = tqdm(total=total_steps, unit="step", desc=desc, disable=rank != 0 or not config.progress_bar)
    run_samples, run_seconds = 0, 0.0
    wall_start = time.perf_counter()
    try:
        epoch = start_epoch
        while not stopped and epoch < config.epochs and (config.max_steps is None or step < config.max_steps):
            model.train()
            train_windows.set_epoch(epoch)
            train_sampler.set_epoch(epoch)
            sums: dict[str, Any] = {}
            count = 0.0
            t0 = time.perf_counter()
            for batch in train_loader:
                batch = batch_to(batch, device)
                losses = module(batch)
                optimizer.zero_grad(set_to_none=True)
                losses["total"].backward()
                if config.max_grad_norm is not None:
                    nn.utils.clip_grad_norm_(model.parameters(), config.max_grad_norm)
                optimizer.step()
                if ema is not None:
                    ema.update_parameters(model)
                size = float(batch["skill"].shape[0])
                for key, value in losses.items():  # kept on the device: no host sync per step
                    sums[key] = sums.get(key, 0.0) + value.detach() * size
                count += size
                step += 1
                bar.update(1)
                if writer is not None and step % config.log_interval == 0:
                    for key, value in losses.items():
                        writer.add_scalar(f"train_step/{key}", value.item(), step)
                if config.max_steps is not None and step >= config.max_steps:
                    break
            seconds = time.perf_counter() - t0
            run_samples += int(count) * world
            run_seconds += seconds
            metrics: dict[str, float] = {"epoch": float(epoch + 1), "step": float(step)}
            metrics.update({f"train/{k}": v for k, v in _mean_losses(sums, count, device, world).items()})
            if val_loader is not None:
                metrics.update({f"val/{k}": v for k, v in evaluate(averaged, val_loader, device, world, config.seed).items()})
            last = epoch + 1 >= config.epochs or (config.max_steps is not None and step >= config.max_steps)
            complete = True
            if validator is not None:
                complete = (epoch + 1) % validate_every == 0 or last
                if complete:
                    metrics.update(_run_validator(validator, averaged, rank, world))
            metrics["samples_per_s"] = count * world / max(seconds, 1e-9)
            history.append(metrics)
            epoch += 1
            best.update(epoch, metrics, averaged, complete)
            stopped = config.patience is not None and best.epochs_since(epoch) >= config.patience
            if writer is not None:
                for key, value in metrics.items():
                    if "/" in key:
                        writer.add_scalar(key, value, step)
                writer.add_scalar("time/samples_per_s", metrics["samples_per_s"], step)
                writer.flush()
            bar.set_postfix(loss=f"{metrics['train/total']:.4f}", epoch=epoch)
            finished = stopped or last
            if epoch % config.checkpoint_interval == 0 or finished:
                if rank == 0:
                    save_checkpoint(
                        out,
                        {
                            "format": CHECKPOINT_FORMAT,
                            "version": 1,
                            "epoch": epoch,
                            "step": step,
                            "model": model.state_dict(),
                            "optimizer": optimizer.state_dict(),
                            "ema": None if ema is None else ema.state_dict(),
                            "torch_rng": th.get_rng_state(),
                            "cuda_rng": th.cuda.get_rng_state(device) if device.type == "cuda" else None,
                            "history": history,
                            "best": best.state(),
                            "stopped": stopped,
                            "fingerprint": fingerprint,
                            "model_config": json.dumps(model.config.to_dict()),
                        },
                        config.keep_checkpoints,
                    )
                    write_json(out / "history.json", history)
                if world > 1:
                    dist.barrier()
            if callback is not None:
                callback(epoch, metrics)
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    if ema is not None:
        model.load_state_dict(ema.module.state_dict())
    best.restore(model)
    return TrainResult(
        history=history,
        epochs=len(history),
        steps=step,
        resumed_from=resumed_from,
        samples_per_s=run_samples / max(run_seconds, 1e-9),
        best_epoch=best.epoch,
        best_value=best.value,
        seconds=time.perf_counter() - wall_start,
    )


def trainable_copy(model: SkillModel) -> SkillModel:
    """A deep copy of a (frozen, library-owned) skill model with gradients enabled again."""
    clone = copy.deepcopy(model)
    for param in clone.parameters():
        param.requires_grad_(True)
    return clone
