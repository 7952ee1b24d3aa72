"""Embedders: weight-free ablations, R3M from a random checkpoint in R3M's format, CLIP loader, dataset cache."""

import sys
import types

import numpy as np
import pytest
import torch
from torch import nn

from sb3_extract.offline import (
    Embedder,
    Trajectory,
    TrajectoryDataset,
    dataset_fingerprint,
    embed_dataset,
    make_embedder,
)
from sb3_extract.offline.backbones import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    CLIPEmbedder,
    R3MEmbedder,
    load_r3m_state_dict,
    resnet,
    save_r3m_checkpoint,
)

torch.set_num_threads(1)


def _dataset(n=3, T=5, hw=16, seed=0):
    rng = np.random.default_rng(seed)
    trajs = [
        Trajectory(
            observations=rng.normal(size=(T + i, 12)),
            actions=rng.normal(size=(T + i, 3)),
            images=rng.integers(0, 256, size=(T + i, hw, hw, 3), dtype=np.uint8),
            states=rng.normal(size=(T + i, 4)),
            name=f"t{i}",
        )
        for i in range(n)
    ]
    return TrajectoryDataset(trajs, source="mem")


# ---------------------------------------------------------------------------------------------------------------
# weight-free embedders
# ---------------------------------------------------------------------------------------------------------------


def test_vector_embedders():
    ds = _dataset()
    state = embed_dataset(ds, make_embedder("state"), progress=False)
    sim = embed_dataset(ds, make_embedder("state", key="states"), progress=False)
    proprio = embed_dataset(ds, make_embedder("proprio"), batch_size=2, progress=False)
    custom = embed_dataset(ds, make_embedder("proprio", indices=[0, 5]), progress=False)
    action = embed_dataset(ds, make_embedder("action"), progress=False)
    for traj, s, x, p, c, a in zip(ds, state, sim, proprio, custom, action, strict=True):
        np.testing.assert_array_equal(s, traj.observations)
        np.testing.assert_array_equal(x, traj.states)
        np.testing.assert_array_equal(p, traj.observations[:, :9])  # Kitchen: 7 arm joints + 2 fingers
        np.testing.assert_array_equal(c, traj.observations[:, [0, 5]])
        np.testing.assert_array_equal(a, traj.actions)
        assert s.dtype == np.float32
    assert isinstance(make_embedder("state"), Embedder)
    for embedder in (make_embedder("state", key="states"), make_embedder("proprio", n_dims=4), make_embedder("action")):
        spec = embedder.spec()  # what a library records to rebuild the embedder later
        assert make_embedder(spec["name"], **spec["kwargs"]).config() == embedder.config()
    with pytest.raises(ValueError, match="selects column 20"):
        make_embedder("proprio", n_dims=21).embed(np.zeros((2, 12)))
    with pytest.raises(ValueError, match="Unknown embedder"):
        make_embedder("vc1")
    no_states = TrajectoryDataset([Trajectory(np.zeros((3, 2)), np.zeros((3, 1)), name="x")])
    with pytest.raises(ValueError, match=r"reads 'states' but trajectory 0 \('x'\) has none"):
        embed_dataset(no_states, make_embedder("state", key="states"), progress=False)
    with pytest.raises(ValueError, match="reads 'images'"):
        embed_dataset(no_states, R3MEmbedder.__new__(R3MEmbedder), progress=False)


# ---------------------------------------------------------------------------------------------------------------
# ResNet naming (so that real R3M checkpoints load) and R3M
# ---------------------------------------------------------------------------------------------------------------


def _torchvision_resnet_keys(block_layers, bottleneck):
    """Parameter/buffer names of torchvision's ResNet (minus ``fc``), enumerated from its documented structure."""
    bn = ["weight", "bias", "running_mean", "running_var", "num_batches_tracked"]
    keys = ["conv1.weight"] + [f"bn1.{b}" for b in bn]
    n_convs = 3 if bottleneck else 2
    for stage, n_blocks in enumerate(block_layers, start=1):
        for i in range(n_blocks):
            p = f"layer{stage}.{i}."
            for c in range(1, n_convs + 1):
                keys += [p + f"conv{c}.weight"] + [p + f"bn{c}.{b}" for b in bn]
            if i == 0 and (stage > 1 or bottleneck):
                keys += [p + "downsample.0.weight"] + [p + f"downsample.1.{b}" for b in bn]
    return keys


@pytest.mark.parametrize(
    "arch, layers, bottleneck, n_params",
    [
        # torchvision's published totals minus the 1000-way fc layer (R3M sets fc = Identity)
        ("resnet18", (2, 2, 2, 2), False, 11_689_512 - 513_000),
        ("resnet34", (3, 4, 6, 3), False, 21_797_672 - 513_000),
        ("resnet50", (3, 4, 6, 3), True, 25_557_032 - 2_049_000),
    ],
)
def test_resnet_matches_torchvision_naming(arch, layers, bottleneck, n_params):
    model = resnet(arch)
    state = model.state_dict()
    assert sorted(state) == sorted(_torchvision_resnet_keys(layers, bottleneck))
    assert sum(p.numel() for p in model.parameters()) == n_params
    if arch == "resnet50":
        assert state["layer4.2.conv3.weight"].shape == (2048, 512, 1, 1)
        assert state["layer1.0.downsample.0.weight"].shape == (256, 64, 1, 1)
        assert state["layer2.0.conv2.weight"].shape == (128, 128, 3, 3)  # v1.5: stride on the 3x3 conv
        assert model.layer2[0].conv2.stride == (2, 2) and model.layer2[0].conv1.stride == (1, 1)
        assert model(torch.zeros(1, 3, 64, 64)).shape == (1, 2048)


@pytest.fixture(scope="module")
def r3m18_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    convnet = resnet("resnet18")
    # make BatchNorm statistics non-trivial so that a wrong normalisation or eval() mode would show
    for m in convnet.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
    path = tmp_path_factory.mktemp("r3m") / "model.pt"
    save_r3m_checkpoint(convnet, path)
    # real R3M checkpoints also hold the language reward model; the loader ignores it
    ckpt = torch.load(path, weights_only=True)
    ckpt["r3m"]["module.lang_rew.0.weight"] = torch.zeros(4, 4)
    torch.save(ckpt, path)
    return path, convnet.eval()


def test_r3m_embeds_like_r3m(r3m18_checkpoint):
    path, convnet = r3m18_checkpoint
    state = torch.load(path, weights_only=True)["r3m"]
    assert all(k.startswith(("module.convnet.", "module.lang_rew.")) for k in state)
    embedder = make_embedder("r3m", checkpoint=path, device="cpu", batch_size=3)
    assert embedder.dim == 512 and embedder.arch == "resnet18"
    frames = np.random.default_rng(0).integers(0, 256, size=(7, 32, 32, 3), dtype=np.uint8)
    out = embedder.embed(frames)
    assert out.shape == (7, 512) and out.dtype == np.float32
    # reference: R3M's forward, obs / 255 then ImageNet Normalize, channels first
    x = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255.0
    x = (x - torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)) / torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    with torch.no_grad():
        expected = convnet(x).numpy()
    np.testing.assert_allclose(out, expected, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(embedder.embed(frames[0]), expected[:1], rtol=1e-4, atol=1e-4)  # single frame
    spec = embedder.spec()
    assert make_embedder(spec["name"], **spec["kwargs"]).config() == embedder.config()
    resized = R3MEmbedder(path, image_size=48, device="cpu")
    assert resized.preprocess(torch.zeros(2, 3, 32, 32)).shape == (2, 3, 48, 48)
    with pytest.raises(ValueError, match="holds a resnet18"):
        R3MEmbedder(path, arch="resnet50")
    with pytest.raises(ValueError, match=r"shape \(N, H, W, 3\)"):
        embedder.embed(np.zeros((2, 3, 32, 32), np.uint8))


def test_r3m_bad_checkpoints(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"R3M checkpoint not found: .*missing\.pt.*load_r3m"):
        make_embedder("r3m", checkpoint=tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="needs checkpoint"):
        make_embedder("r3m")
    torch.save({"model": {}}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="expected a dict with key 'r3m'"):
        load_r3m_state_dict(tmp_path / "other.pt")
    torch.save({"r3m": {"module.lang_rew.0.weight": torch.zeros(2)}}, tmp_path / "nolayers.pt")
    with pytest.raises(ValueError, match="no 'module.convnet"):
        load_r3m_state_dict(tmp_path / "nolayers.pt")
    state = {"module.convnet." + k: v for k, v in resnet("resnet18").state_dict().items()}
    state["module.convnet.conv1.weight"] = torch.zeros(64, 3, 3, 3)
    torch.save({"r3m": state}, tmp_path / "wrong_shape.pt")
    with pytest.raises(ValueError, match="does not match a torchvision-style resnet18"):
        R3MEmbedder(tmp_path / "wrong_shape.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="weights-only"):
        load_r3m_state_dict(tmp_path / "garbage.pt")


def test_r3m_dataset_cache(r3m18_checkpoint, tmp_path, monkeypatch):
    path, _ = r3m18_checkpoint
    ds = _dataset(hw=16)
    embedder = make_embedder("r3m", checkpoint=path, device="cpu")
    first = embed_dataset(ds, embedder, batch_size=4, cache_dir=tmp_path, progress=False)
    assert [len(e) for e in first] == [5, 6, 7]
    np.testing.assert_allclose(first[1], embedder.embed(ds[1].images), rtol=1e-5, atol=1e-5)
    files = list(tmp_path.glob("r3m-*.npz"))
    assert len(files) == 1 and not list(tmp_path.glob("*.tmp"))

    def fail(*args, **kwargs):
        raise AssertionError("embedding recomputed although cached")

    monkeypatch.setattr(embedder, "embed", fail)
    second = embed_dataset(ds, embedder, cache_dir=tmp_path, progress=False)
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    # different content -> different key -> recomputed
    ds[0].images[0, 0, 0, 0] ^= 1
    with pytest.raises(AssertionError, match="recomputed"):
        embed_dataset(ds, embedder, cache_dir=tmp_path, progress=False)


def test_fingerprint_depends_on_config_and_content():
    ds = _dataset()
    a = dataset_fingerprint(ds, make_embedder("proprio", n_dims=3))
    assert a == dataset_fingerprint(ds, make_embedder("proprio", n_dims=3))
    assert a != dataset_fingerprint(ds, make_embedder("proprio", n_dims=4))
    ds[2].observations[1, 0] += 1.0
    assert a != dataset_fingerprint(ds, make_embedder("proprio", n_dims=3))


# ---------------------------------------------------------------------------------------------------------------
# CLIP: open_clip (and torchvision) are not installable beside this torch, so test the loader around it
# ---------------------------------------------------------------------------------------------------------------


def test_clip_without_open_clip_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "open_clip", None)  # makes `import open_clip` raise ImportError
    with pytest.raises(ImportError, match=r"sb3-extract\[clip\]"):
        make_embedder("clip", pretrained="openai")


def test_clip_missing_weights_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"CLIP weights file not found: .*vit\.bin"):
        make_embedder("clip", pretrained=str(tmp_path / "vit.bin"))


class _FakeVisual(nn.Module):
    image_size = 24
    output_dim = 6
    preprocess_cfg = {"mean": (0.5, 0.5, 0.5), "std": (0.25, 0.25, 0.25)}


class _FakeClip(nn.Module):
    """Stands in for an open_clip model: records its inputs, a fixed linear image head."""

    def __init__(self):
        super().__init__()
        self.visual = _FakeVisual()
        self.head = nn.Linear(3, 6)
        self.inputs = []

    def encode_image(self, x):
        self.inputs.append(x.clone())
        return self.head(x.mean(dim=(2, 3)))


def test_clip_loader_with_stand_in_open_clip(tmp_path, monkeypatch):
    calls = {}
    weights = tmp_path / "clip.safetensors"
    weights.write_bytes(b"x")

    def create_model(name, pretrained=None, device=None):
        calls.update(name=name, pretrained=pretrained, device=str(device))
        return _FakeClip()

    monkeypatch.setitem(sys.modules, "open_clip", types.SimpleNamespace(create_model=create_model))
    embedder = make_embedder("clip", model_name="ViT-B-32", pretrained=str(weights), device="cpu", batch_size=2)
    assert calls == {"name": "ViT-B-32", "pretrained": str(weights), "device": "cpu"}
    assert embedder.dim == 6 and isinstance(embedder, CLIPEmbedder)
    assert embedder.spec() == {
        "name": "clip",
        "kwargs": {"model_name": "ViT-B-32", "pretrained": str(weights), "normalize": True},
    }
    frames = np.full((5, 32, 48, 3), 255, dtype=np.uint8)
    out = embedder.embed(frames)
    assert out.shape == (5, 6)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, rtol=1e-5)  # L2-normalised
    seen = embedder.model.inputs
    assert [x.shape[0] for x in seen] == [2, 2, 1]  # batched
    assert seen[0].shape[1:] == (3, 24, 24)  # resized shorter side + centre crop to the model's size
    np.testing.assert_allclose(seen[0].numpy(), 2.0, atol=1e-3)  # (1.0 - 0.5) / 0.25 with the model's mean/std
    with pytest.raises(RuntimeError, match="could not load"):
        monkeypatch.setitem(
            sys.modules,
            "open_clip",
            types.SimpleNamespace(create_model=lambda *a, **k: (_ for _ in ()).throw(OSError("offline"))),
        )
        make_embedder("clip", pretrained="openai")


def test_r3m_on_lazy_hdf5_images(r3m18_checkpoint, tmp_path):
    """LIBERO layout -> lazily read, flipped frames -> R3M embeddings, batch by batch."""
    import h5py

    from sb3_extract.offline import load_hdf5

    path, _ = r3m18_checkpoint
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, size=(9, 16, 16, 3), dtype=np.uint8)
    with h5py.File(tmp_path / "demo.hdf5", "w") as f:
        g = f.create_group("data/demo_0")
        g.create_dataset("actions", data=rng.normal(size=(9, 7)))
        g.create_dataset("obs/joint_states", data=rng.normal(size=(9, 7)))
        g.create_dataset("obs/agentview_rgb", data=frames)
    embedder = make_embedder("r3m", checkpoint=path, device="cpu")
    with load_hdf5(tmp_path / "demo.hdf5") as ds:
        (emb,) = embed_dataset(ds, embedder, batch_size=4, progress=False)
    np.testing.assert_allclose(emb, embedder.embed(frames[:, ::-1].copy()), rtol=1e-5, atol=1e-5)


def test_sharded_embedding_merges(tmp_path, monkeypatch):
    ds = _dataset(n=5)
    embedder = make_embedder("proprio", n_dims=4)
    direct = embed_dataset(ds, embedder, progress=False)
    parts = [embed_dataset(ds, embedder, cache_dir=tmp_path, progress=False, shard=(r, 2)) for r in range(2)]
    assert [len(p) for p in parts] == [3, 2]  # trajectories 0, 2, 4 and 1, 3
    np.testing.assert_array_equal(parts[1][0], direct[1])
    assert len(list(tmp_path.glob("proprio-*-shard*of2.npz"))) == 2

    def fail(*args, **kwargs):
        raise AssertionError("embedding recomputed although all shards are cached")

    monkeypatch.setattr(embedder, "embed", fail)
    merged = embed_dataset(ds, embedder, cache_dir=tmp_path, progress=False)
    assert all(np.array_equal(a, b) for a, b in zip(merged, direct, strict=True))
    with pytest.raises(ValueError, match="rank < world"):
        embed_dataset(ds, embedder, shard=(2, 2), progress=False)
