import dataclasses
import json

import numpy as np
import pytest
import torch as th
from _offline_data import TINY, extract, make_dataset, tiny_config

from sb3_extract.library import SkillLibrary
from sb3_extract.offline.checkpoints import list_checkpoints, run_fingerprint
from sb3_extract.offline.cluster import Segment, SkillClusterer
from sb3_extract.offline.datasets import Trajectory, TrajectoryDataset
from sb3_extract.offline.pretrain import PretrainConfig, build_windows, pretrain_library
from sb3_extract.offline.segments import SkillWindows, obs_spec_for, segments_to_array
from sb3_extract.offline.training import _loader, evaluate, split_segments
from sb3_extract.skill_model import SkillModel, SkillModelConfig
from sb3_extract.testing import PointGoalEnv
from sb3_extract.wrapper import SkillEnvWrapper


class _Interrupt(Exception):
    pass


def test_windows_pad_mask_progress_by_hand():
    dataset = make_dataset(n_traj=2, length=12)
    # segment of 10 steps with max_len 4: a window of 4 at a random offset; segment of 3 steps: padded to 4
    segments = [Segment(0, 2, 12, 1), Segment(1, 5, 8, 0)]
    spec = obs_spec_for(dataset, "vector")
    windows = SkillWindows(dataset, segments, n_skills=2, max_len=4, obs_spec=spec, seed=3)
    offsets = set()
    for epoch in range(8):
        windows.set_epoch(epoch)
        batch = windows[[0, 1]]
        offset = int(windows.offsets[0])
        offsets.add(offset)
        assert 0 <= offset <= 6 and windows.offsets[1] == 0
        assert batch["actions"].shape == (2, 4, 2) and batch["mask"].tolist() == [[True] * 4, [True] * 3 + [False]]
        np.testing.assert_allclose(batch["actions"][0], dataset[0].actions[2 + offset : 6 + offset])
        np.testing.assert_allclose(batch["actions"][1, :3], dataset[1].actions[5:8])
        assert float(batch["actions"][1, 3].abs().sum()) == 0.0
        np.testing.assert_allclose(batch["progress"][0], (offset + np.arange(1, 5)) / 10, rtol=1e-6)
        np.testing.assert_allclose(batch["progress"][1], [1 / 3, 2 / 3, 1.0, 0.0], rtol=1e-6)
        np.testing.assert_allclose(batch["obs"][0], dataset[0].observations[2 + offset])
        np.testing.assert_allclose(batch["obs"][1], dataset[1].observations[5])
        # the recorded action just before each window (start_from_previous_action's first fed-back action)
        np.testing.assert_allclose(batch["prev_action"][0], dataset[0].actions[1 + offset])
        np.testing.assert_allclose(batch["prev_action"][1], dataset[1].actions[4])
        assert batch["skill"].tolist() == [1, 0]
    assert len(offsets) > 1  # offsets are redrawn per epoch
    windows.set_epoch(5)
    first = windows.offsets.copy()
    windows.set_epoch(5)
    np.testing.assert_array_equal(first, windows.offsets)  # and depend only on (seed, epoch)


def test_windows_previous_action_is_zero_at_a_trajectory_start():
    dataset = make_dataset(n_traj=2, length=12)
    spec = obs_spec_for(dataset, "vector")
    # the second trajectory's first window must not read the first trajectory's last action
    windows = SkillWindows(dataset, [Segment(1, 0, 3, 0), Segment(0, 0, 2, 1)], n_skills=2, max_len=4, obs_spec=spec)
    assert float(np.abs(dataset[0].actions[-1]).sum()) > 0.0
    assert batch_zero(windows[[0, 1]]["prev_action"])


def batch_zero(tensor: th.Tensor) -> bool:
    return bool((tensor == 0).all())


def test_windows_give_every_step_observation_for_closed_loop():
    dataset = make_dataset(n_traj=2, length=12)
    segments = [Segment(0, 2, 12, 1), Segment(1, 5, 8, 0)]
    spec = obs_spec_for(dataset, "vector")
    windows = SkillWindows(dataset, segments, n_skills=2, max_len=4, obs_spec=spec, seed=3, step_obs=True)
    batch = windows[[0, 1]]
    offset = int(windows.offsets[0])
    assert batch["step_obs"].shape == (2, 4, dataset.obs_dim)
    np.testing.assert_allclose(batch["step_obs"][0], dataset[0].observations[2 + offset : 6 + offset])
    np.testing.assert_allclose(batch["step_obs"][1, :3], dataset[1].observations[5:8])
    np.testing.assert_allclose(batch["step_obs"][1, 3], dataset[1].observations[7])  # padding repeats the last state
    np.testing.assert_allclose(batch["step_obs"][:, 0], batch["obs"])
    images = SkillWindows(make_dataset(n_traj=1, length=10, images=True, image_size=16), [Segment(0, 1, 4, 1)],
                          n_skills=2, max_len=4, obs_spec={"type": "image", "shape": [6, 16, 16]}, step_obs=True)[[0]]
    assert images["step_obs"].shape == (1, 3, 6, 16, 16) and th.equal(images["step_obs"][:, 0], images["obs"])


@pytest.mark.parametrize("exclude, prior_exclude", [((), ()), ((1,), ()), ((1,), (1,))])
def test_closed_loop_library_pretrains_and_runs_in_wrapper(tmp_path, exclude, prior_exclude):
    dataset = make_dataset()
    config = tiny_config(epochs=2, decoder="closed_loop", decoder_obs_exclude=list(exclude),
                         prior_obs_exclude=list(prior_exclude))
    library = pretrain_library(dataset, extract(dataset), config, tmp_path / "run")
    loaded = SkillLibrary.load(tmp_path / "run" / "library")
    assert loaded.closed_loop and library.stats["pretrain"]["best_epoch"] in (1, 2)
    assert loaded.config.decoder_obs_exclude == exclude and loaded.config.prior_obs_exclude == prior_exclude
    if prior_exclude:  # PriorSAC's policy starts as a copy of these priors, exclusion included
        from sb3_extract import PriorSAC

        model = PriorSAC("SkillPolicy", SkillEnvWrapper(PointGoalEnv(), loaded), learning_starts=0, batch_size=4)
        model.learn(8)
        obs = np.zeros((1, *model.observation_space.shape), dtype=np.float32)
        changed = obs.copy()
        changed[0, 1] = 5.0
        with th.no_grad():
            first = model.policy.actor.arg_net(th.as_tensor(obs))[0]
            assert th.equal(first, model.policy.actor.arg_net(th.as_tensor(changed))[0])
    env = SkillEnvWrapper(PointGoalEnv(), loaded)
    env.reset(seed=0)
    _, _, _, _, info = env.step({"skill": 1, "arg": np.zeros(loaded.z_dim, dtype=np.float32)})
    assert 1 <= info["skill_steps"] <= loaded.max_skill_len


def test_decoder_obs_noise_trains_the_library_and_stays_out_of_its_validation(tmp_path):
    dataset = make_dataset(n_traj=8, length=20)
    extraction = extract(dataset)
    config = tiny_config(epochs=2, val_fraction=0.25, decoder="closed_loop", decoder_obs_noise=0.3)
    library = pretrain_library(dataset, extraction, config, tmp_path / "run")
    assert SkillLibrary.load(tmp_path / "run" / "library").config.decoder_obs_noise == 0.3
    clean = SkillModel(dataclasses.replace(library.config, decoder_obs_noise=0.0))
    clean.load_state_dict(library.model.state_dict())
    _, val = build_windows(dataset, segments_to_array(extraction.segments), library.config, config, None)
    val.set_epoch(0)
    loader, _ = _loader(val, 4, False, 0, 0, 1, 0)
    library.model.train()  # as the training loop leaves it: evaluate() itself must switch the noise off
    assert evaluate(library.model, loader, th.device("cpu"), 1, 0) == evaluate(clean, loader, th.device("cpu"), 1, 0)


def test_frame_stack_repeats_first_frame_and_keeps_labels():
    dataset = make_dataset(n_traj=1, length=10, images=True, image_size=16)
    spec = obs_spec_for(dataset, "image", frame_stack=4)
    assert spec == {"type": "image", "shape": [12, 16, 16]}
    windows = SkillWindows(dataset, [Segment(0, 1, 4, 1), Segment(0, 4, 10, 0)], n_skills=2, max_len=8, obs_spec=spec)
    batch = windows[[0, 1]]
    images = batch["obs"]
    assert images.dtype == th.uint8 and images.shape == (2, 12, 16, 16)
    # frame k occupies channels 3k..3k+2, oldest first; steps before 0 repeat frame 0
    assert images[0, ::3, 0, 0].tolist() == [0, 0, 0, 1]
    assert images[1, ::3, 0, 0].tolist() == [1, 2, 3, 4]
    assert batch["skill"].tolist() == [1, 0]  # labels are untouched by the padding (the reference code's bug)


def test_split_by_trajectory():
    segments = np.array([[t, 0, 5, t % 2] for t in range(10)] + [[0, 5, 9, 1]])
    train, val = split_segments(segments, 10, 0.2, seed=0)
    assert len(train) + len(val) == len(segments)
    assert not set(train[:, 0]) & set(val[:, 0]) and len(set(val[:, 0])) == 2


def test_pretrain_library_loads_and_runs_in_wrapper(tmp_path):
    dataset = make_dataset()
    extraction = extract(dataset)
    config = tiny_config(epochs=2, tensorboard=True)
    library = pretrain_library(dataset, extraction, config, tmp_path / "run", embedder={"name": "action", "kwargs": {}})
    path = tmp_path / "run" / "library"
    loaded = SkillLibrary.load(path)
    assert loaded.n_skills == 2 and loaded.config.action_dim == 2 and loaded.env_id == "PointGoal-v0"
    assert loaded.embedder["name"] == "action"
    stats = loaded.stats["pretrain"]
    assert sum(stats["segments_per_skill"]) == len(extraction.segments) == stats["n_segments"]
    assert stats["n_train_segments"] + stats["n_val_segments"] == len(extraction.segments)
    assert stats["epochs"] == 2 and np.isfinite(stats["final_losses"]["train/total"])
    assert "val/total" in stats["final_losses"]
    # the saved clustering model labels data exactly like the fitted one
    clusterer = SkillClusterer.from_arrays(loaded.clustering)
    np.testing.assert_allclose(clusterer.centres, extraction.clusterer.centres)
    for key, value in library.model.state_dict().items():
        th.testing.assert_close(value, loaded.model.state_dict()[key])
    assert list((tmp_path / "run" / "tensorboard").glob("events.out.tfevents.*"))
    assert len(json.loads((tmp_path / "run" / "history.json").read_text())) == 2

    env = SkillEnvWrapper(PointGoalEnv(), str(path))
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step({"skill": 1, "arg": np.zeros(loaded.z_dim, dtype=np.float32)})
    assert obs.shape == (4,) and 1 <= info["skill_steps"] <= loaded.max_skill_len


def test_training_reduces_loss(tmp_path):
    dataset = make_dataset(n_traj=4, length=20)
    config = tiny_config(epochs=25, val_fraction=0.0, lr=3e-3)
    library = pretrain_library(dataset, extract(dataset), config, tmp_path / "run")
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    assert history[-1]["train/recon"] < 0.5 * history[0]["train/recon"]
    assert history[-1]["train/total"] < history[0]["train/total"]
    assert library.stats["pretrain"]["steps"] == history[-1]["step"]


def test_best_epoch_on_held_out_open_loop_error_is_kept(tmp_path):
    dataset = make_dataset(n_traj=8, length=20)
    extraction = extract(dataset)
    config = tiny_config(epochs=12, lr=3e-2, val_fraction=0.25)
    assert config.best_metric == "val/rollout_recon"
    library = pretrain_library(dataset, extraction, config, tmp_path / "run")
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    errors = [h["val/rollout_recon"] for h in history]
    stats = library.stats["pretrain"]
    assert len(history) == 12 and stats["best_epoch"] == int(np.argmin(errors)) + 1
    assert stats["best_value"] == pytest.approx(min(errors))
    # the library holds that epoch's weights: its open-loop error on the held-out windows is the best one
    _, val = build_windows(dataset, segments_to_array(extraction.segments), library.config, config, None)
    val.set_epoch(0)
    th.manual_seed(0)
    assert library.model.rollout_error(val[list(range(len(val)))]).item() == pytest.approx(min(errors), rel=1e-4)


def _weights_sum(model):
    return float(sum(param.double().sum() for param in model.parameters()))


def test_a_validator_picks_the_epoch_and_leaves_the_training_as_it_was(tmp_path):
    dataset = make_dataset(n_traj=8, length=20)
    extraction = extract(dataset)
    scores = iter([5.0, 3.0, 4.0])
    seen = []

    def validator(library):
        assert isinstance(library, SkillLibrary)
        assert not any(param.requires_grad for param in library.model.parameters())
        seen.append(_weights_sum(library.model))
        return {"miss": next(scores)}

    config = tiny_config(epochs=9, lr=3e-2, val_fraction=0.25, best_metric="val/miss")
    library = pretrain_library(dataset, extraction, config, tmp_path / "run", validator=validator, validate_every=3)
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    assert [h["epoch"] for h in history if "val/miss" in h] == [3, 6, 9]
    assert [h["val/miss"] for h in history if "val/miss" in h] == [5.0, 3.0, 4.0]
    stats = library.stats["pretrain"]
    assert (stats["best_metric"], stats["best_epoch"], stats["best_value"]) == ("val/miss", 6, 3.0)
    # the library holds the weights the validator saw at epoch 6
    assert _weights_sum(library.model) == pytest.approx(seen[1], rel=1e-12)
    # and the training itself is the unvalidated run's, epoch for epoch
    plain = tiny_config(epochs=9, lr=3e-2, val_fraction=0.25, best_metric=None)
    pretrain_library(dataset, extraction, plain, tmp_path / "plain")
    unvalidated = json.loads((tmp_path / "plain" / "history.json").read_text())
    assert [h["train/total"] for h in history] == [h["train/total"] for h in unvalidated]


def test_a_validator_is_checked(tmp_path):
    dataset = make_dataset(n_traj=8, length=20)
    extraction = extract(dataset)
    config = tiny_config(epochs=2, val_fraction=0.25, best_metric="val/miss")
    with pytest.raises(ValueError, match="validate_every"):
        pretrain_library(dataset, extraction, config, tmp_path / "a", validator=lambda lib: {"miss": 0.0},
                         validate_every=0)
    assert not (tmp_path / "a").exists()  # refused before anything is written
    with pytest.raises(TypeError, match="mapping"):
        pretrain_library(dataset, extraction, config, tmp_path / "b", validator=lambda lib: 0.5)
    # a best_metric that neither the validation nor the validator computes
    with pytest.raises(ValueError, match="val/miss.*available.*val/hit"):
        pretrain_library(dataset, extraction, config, tmp_path / "c", validator=lambda lib: {"hit": 1.0})


def test_patience_stops_training(tmp_path):
    dataset = make_dataset(n_traj=8, length=20)
    extraction = extract(dataset)
    config = tiny_config(epochs=60, lr=3e-2, val_fraction=0.25, patience=3)
    library = pretrain_library(dataset, extraction, config, tmp_path / "run")
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    best = library.stats["pretrain"]["best_epoch"]
    assert len(history) == best + 3 < 60
    # a resumed run that had stopped stays stopped
    resumed = pretrain_library(dataset, extraction, config, tmp_path / "run", resume=True)
    assert resumed.stats["pretrain"]["epochs"] == len(history)
    with pytest.raises(ValueError, match="patience"):
        PretrainConfig(patience=3, best_metric=None)
    with pytest.raises(ValueError, match="best_metric"):
        PretrainConfig(best_metric="train/recon")


def test_worker_processes_give_the_same_model(tmp_path):
    dataset = make_dataset(n_traj=4, length=16)
    extraction = extract(dataset)
    libraries = [
        pretrain_library(dataset, extraction, tiny_config(epochs=2, num_workers=workers), tmp_path / f"w{workers}")
        for workers in (0, 2)
    ]
    for key, value in libraries[0].model.state_dict().items():
        assert th.equal(libraries[1].model.state_dict()[key], value), key


def test_image_and_language_priors(tmp_path):
    dataset = make_dataset(n_traj=3, length=12, images=True, language=True)
    language = np.stack([np.eye(3, dtype=np.float32)[int(t.language[-1])] for t in dataset])
    config = tiny_config(epochs=1, obs_type="both", frame_stack=2, language_cond=True)
    pretrain_library(dataset, extract(dataset), config, tmp_path / "run", language_embeddings=language)
    loaded = SkillLibrary.load(tmp_path / "run" / "library")
    assert loaded.obs_spec["type"] == "dict"
    assert loaded.obs_spec["keys"]["image"]["shape"] == [6, 16, 16]
    assert loaded.obs_spec["keys"]["language"]["shape"] == [3] and loaded.config.cond_dim == 3


@pytest.mark.parametrize("ema_decay", [None, 0.5])
def test_resume_after_interruption_loses_no_epoch(tmp_path, ema_decay):
    dataset = make_dataset(n_traj=5, length=20)
    extraction = extract(dataset)
    config = tiny_config(epochs=4, ema_decay=ema_decay)
    reference = pretrain_library(dataset, extraction, config, tmp_path / "full")

    def interrupt(epoch, metrics):
        if epoch == 2:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        pretrain_library(dataset, extraction, config, tmp_path / "cut", callback=interrupt)
    assert [p.name for p in list_checkpoints(tmp_path / "cut")] == ["epoch_00001.pt", "epoch_00002.pt"]
    assert not (tmp_path / "cut" / "library").exists()
    # a fresh run into a folder with checkpoints is refused (nothing overwritten)
    with pytest.raises(ValueError, match="resume"):
        pretrain_library(dataset, extraction, config, tmp_path / "cut")

    epochs_seen = []
    resumed = pretrain_library(
        dataset, extraction, config, tmp_path / "cut", resume=True, callback=lambda epoch, metrics: epochs_seen.append(epoch)
    )
    assert epochs_seen == [3, 4]  # continued after the last finished epoch
    history = json.loads((tmp_path / "cut" / "history.json").read_text())
    full_history = json.loads((tmp_path / "full" / "history.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2, 3, 4]
    for mine, theirs in zip(history, full_history, strict=True):
        assert mine["train/total"] == pytest.approx(theirs["train/total"], rel=1e-5)
        assert mine["val/rollout_recon"] == pytest.approx(theirs["val/rollout_recon"], rel=1e-5)  # the average too
    # same RNG stream, same data order: identical weights to the uninterrupted run
    for key, value in reference.model.state_dict().items():
        th.testing.assert_close(resumed.model.state_dict()[key], value)

    # a checkpoint of another configuration is not silently resumed
    with pytest.raises(ValueError, match="fingerprint"):
        pretrain_library(dataset, extraction, tiny_config(epochs=5, z_dim=3), tmp_path / "cut", resume=True)
    with pytest.raises(ValueError, match="fingerprint"):  # nor one with or without a weight average
        pretrain_library(dataset, extraction, tiny_config(epochs=5, ema_decay=0.9 if ema_decay is None else None),
                         tmp_path / "cut", resume=True)


def test_ema_validates_picks_and_saves_the_average_of_the_weights(tmp_path):
    dataset = make_dataset(n_traj=8, length=20)
    extraction = extract(dataset)

    def train(steps, **overrides):
        config = tiny_config(epochs=5, max_steps=steps, val_fraction=0.25, best_metric=None, **overrides)
        library = pretrain_library(dataset, extraction, config, tmp_path / f"run_{steps}_{len(overrides)}")
        return library, config

    after_one, after_two = train(1)[0].model.state_dict(), train(2)[0].model.state_dict()
    library, config = train(2, ema_decay=0.25)
    for name, value in library.model.state_dict().items():  # w_ema = d w_1 + (1 - d) w_2 (the first step copies)
        th.testing.assert_close(value, 0.25 * after_one[name] + 0.75 * after_two[name], rtol=1e-5, atol=1e-6)
    assert any(not th.allclose(library.model.state_dict()[k], after_two[k]) for k in after_two)
    # what was validated is what was saved
    history = json.loads((tmp_path / "run_2_1" / "history.json").read_text())
    _, val = build_windows(dataset, segments_to_array(extraction.segments), library.config, config, None)
    val.set_epoch(0)
    loader, _ = _loader(val, config.batch_size, False, 0, 0, 1, 0)
    assert history[-1]["val/rollout_recon"] == pytest.approx(
        evaluate(library.model, loader, th.device("cpu"), 1, config.seed)["rollout_recon"], rel=1e-5)
    with pytest.raises(ValueError, match="ema_decay"):
        tiny_config(ema_decay=1.0)


def test_a_setting_added_later_keeps_the_fingerprint_at_its_default():
    segments = np.array([[0, 0, 5, 1]])
    config = tiny_config(decoder="closed_loop")
    model_config = SkillModelConfig(action_dim=2, obs_spec={"type": "vector", "shape": [4]}, decoder="closed_loop")

    class WrittenBefore:  # the model config of a run checkpointed before decoder_obs_noise existed
        def to_dict(self):
            return {k: v for k, v in model_config.to_dict().items() if k != "decoder_obs_noise"}

    assert run_fingerprint(segments, model_config, config) == run_fingerprint(segments, WrittenBefore(), config)
    noisy = dataclasses.replace(model_config, decoder_obs_noise=0.02)
    assert run_fingerprint(segments, noisy, config) != run_fingerprint(segments, model_config, config)


def test_keyboard_interrupt_mid_epoch_resumes_from_last_finished_epoch(tmp_path, monkeypatch):
    dataset = make_dataset(n_traj=6, length=24)
    extraction = extract(dataset)
    config = tiny_config(epochs=3, val_fraction=0.0, batch_size=4)
    reference = pretrain_library(dataset, extraction, config, tmp_path / "full")
    calls = {"n": 0}
    original = SkillWindows.__getitem__
    batches_per_epoch = -(-len(extraction.segments) // 4)
    assert batches_per_epoch >= 2

    def flaky(self, indices):
        calls["n"] += 1
        if calls["n"] == batches_per_epoch + 2:  # second batch of the second epoch
            raise KeyboardInterrupt
        return original(self, indices)

    monkeypatch.setattr(SkillWindows, "__getitem__", flaky)
    with pytest.raises(KeyboardInterrupt):
        pretrain_library(dataset, extraction, config, tmp_path / "cut")
    assert [p.name for p in list_checkpoints(tmp_path / "cut")] == ["epoch_00001.pt"]
    monkeypatch.setattr(SkillWindows, "__getitem__", original)
    resumed = pretrain_library(dataset, extraction, config, tmp_path / "cut", resume=True)
    assert resumed.stats["pretrain"]["epochs"] == 3
    for key, value in reference.model.state_dict().items():
        th.testing.assert_close(resumed.model.state_dict()[key], value)


def test_bad_input_raises_and_leaves_outputs_intact(tmp_path):
    dataset = make_dataset(n_traj=3, length=12)
    extraction = extract(dataset)
    config = tiny_config(epochs=1)
    pretrain_library(dataset, extraction, config, tmp_path / "run")
    weights = tmp_path / "run" / "library" / "model.safetensors"
    before = weights.read_bytes()

    empty = TrajectoryDataset([], source="empty")
    with pytest.raises(ValueError, match="empty"):
        pretrain_library(empty, extraction, config, tmp_path / "run", resume=True)

    bad = [Trajectory(t.observations, t.actions.copy(), name=t.name) for t in dataset]
    bad[1].actions[3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        pretrain_library(TrajectoryDataset(bad, source="nan"), extraction, config, tmp_path / "run", resume=True)

    short = TrajectoryDataset([Trajectory(t.observations[:5], t.actions[:5]) for t in dataset], source="short")
    with pytest.raises(ValueError, match="different dataset"):
        pretrain_library(short, extraction, config, tmp_path / "run", resume=True)

    with pytest.raises(ValueError, match="needs images"):
        pretrain_library(dataset, extraction, tiny_config(obs_type="image"), tmp_path / "run", resume=True)
    with pytest.raises(ValueError, match="obs_type"):
        PretrainConfig(obs_type="pixels")
    assert weights.read_bytes() == before


# the flat form PretrainConfig had before the architecture was nested: runs, libraries and bench cache keys store it
FLAT_KEYS_0_1 = {
    "epochs", "max_steps", "batch_size", "lr", "weight_decay", "max_grad_norm", "val_fraction", "seed",
    "checkpoint_interval", "keep_checkpoints", "device", "num_workers", "tensorboard", "progress_bar", "log_interval",
    "best_metric", "patience", "max_len", "z_dim", "hidden_dim", "prior_hidden_dim", "prior_layers",
    "image_features_dim", "beta", "skill_prior_smoothing", "use_progress", "autoregressive", "decoder_training",
    "decoder", "squash_args", "obs_type", "frame_stack", "language_cond", "progress_threshold", "z_max",
}  # fmt: skip


def test_architecture_is_defined_once_and_nested_in_the_pretraining_config():
    import dataclasses

    from sb3_extract.skill_model import SkillArchitecture, SkillModelConfig

    arch = {f.name for f in dataclasses.fields(SkillArchitecture)}
    assert arch <= {f.name for f in dataclasses.fields(SkillModelConfig)}
    assert not arch & {f.name for f in dataclasses.fields(PretrainConfig)}  # no second copy of the fields
    flat = tiny_config(epochs=3, z_dim=3, decoder="closed_loop")
    tiny_arch = {k: v for k, v in TINY.items() if k in arch}
    assert flat.model == SkillArchitecture(**{**tiny_arch, "z_dim": 3, "decoder": "closed_loop"})
    assert flat == PretrainConfig.from_dict({**flat.to_dict()})  # the flat form round-trips
    assert set(flat.to_dict()) == FLAT_KEYS_0_1  # ... and is the 0.1 form (stored configs, bench cache keys)
    hidden = PretrainConfig.from_dict({**flat.to_dict(), "decoder_obs_exclude": [1]})  # a later field, once set
    assert hidden.to_dict()["decoder_obs_exclude"] == (1,) and PretrainConfig.from_dict(hidden.to_dict()) == hidden
    nested = {k: v for k, v in flat.to_dict().items() if k not in arch}
    assert PretrainConfig.from_dict({**nested, "model": dataclasses.asdict(flat.model)}) == flat
    model = flat.model_config(action_dim=2, obs_spec={"type": "vector", "shape": [4]}, n_skills=3)
    assert model.architecture == flat.model and model.arg_bound == flat.z_max
    with pytest.raises(ValueError, match="Unknown SkillArchitecture keys"):
        PretrainConfig.from_dict({"model": {"widht": 3}})
    with pytest.raises(ValueError, match="z_dim must be >= 1"):
        PretrainConfig.from_dict({"z_dim": 0})
