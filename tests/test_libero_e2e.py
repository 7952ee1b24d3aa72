"""LIBERO-style language-conditioned pipeline on robosuite, end to end, and the LIBERO adapter's checks.

End to end (tiny): scripted Lift demos in LIBERO's HDF5 layout -> ``load_hdf5`` -> skill extraction -> pretraining with
every network conditioned on the 384-d instruction embedding -> fine-tuning on "target" demos labelled with the saved
clustering -> ``SkillEnvWrapper`` over the robosuite env with ``{"image", "state", "language"}`` observations ->
``PriorSAC("MultiInputSkillPolicy")`` for a few decisions.

The LIBERO adapter cannot build a LIBERO scene here (no assets, and LIBERO needs robosuite 1.4): its tests check that
it reads the task list and instructions from an installed package layout and names exactly what is missing.
"""

import importlib.metadata
import importlib.util
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from _offline_data import TINY_TRAINING, tiny_config
from scipy.spatial.transform import Rotation

from sb3_extract.envs import libero_env
from sb3_extract.envs.libero_env import (
    LiberoEnv,
    bddl_instruction,
    check_libero_install,
    libero_state,
    libero_tasks,
    quat_to_axis_angle,
)

th.set_num_threads(1)

TASKS = [
    "LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket",
    "KITCHEN_SCENE3_turn_on_the_stove",
]


# ---------------------------------------------------------------------------------------------- LIBERO adapter
@pytest.fixture
def fake_libero(tmp_path, monkeypatch):
    """The file layout of an installed ``libero`` 0.1.1 without its assets; importing it would fail loudly."""
    root = tmp_path / "site" / "libero"
    inner = root / "libero"
    (inner / "benchmark").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (inner / "__init__.py").write_text("raise RuntimeError('LIBERO must not be imported before the checks pass')\n")
    task_map = {"libero_10": TASKS, "libero_90": [], "libero_goal": [], "libero_object": [], "libero_spatial": []}
    (inner / "benchmark" / "libero_suite_task_map.py").write_text(f"libero_task_map = {task_map!r}\n")
    (inner / "bddl_files" / "libero_10").mkdir(parents=True)
    (inner / "init_files" / "libero_10").mkdir(parents=True)
    for name in TASKS:
        words = name.split("SCENE")[1].split("_", 1)[1].replace("_", " ")
        (inner / "bddl_files" / "libero_10" / f"{name}.bddl").write_text(
            f"(define (problem x)\n  (:language {words.capitalize()})\n)"
        )
        (inner / "init_files" / "libero_10" / f"{name}.pruned_init").write_bytes(b"")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.setenv("LIBERO_CONFIG_PATH", str(tmp_path / "libero_config"))
    for name in [m for m in sys.modules if m == "libero" or m.startswith("libero.")]:
        monkeypatch.delitem(sys.modules, name)
    importlib.invalidate_caches()
    return inner


def test_libero_tasks_from_the_package(fake_libero):
    tasks = libero_tasks("libero_10")
    assert [t.name for t in tasks] == TASKS
    assert tasks[0].instruction == "put both the alphabet soup and the tomato sauce in the basket"
    assert tasks[1].instruction == "turn on the stove"
    bddl = fake_libero / "bddl_files" / "libero_10" / tasks[1].bddl_file
    assert bddl_instruction(bddl) == "Turn on the stove"
    with pytest.raises(ValueError, match="Unknown LIBERO suite"):
        libero_tasks("libero_100")


def test_libero_names_what_is_missing(fake_libero, monkeypatch):
    real_version = importlib.metadata.version
    # robosuite 1.5 (or none) installed: LIBERO needs 1.4
    with pytest.raises(ImportError, match=r"robosuite 1\.4"):
        LiberoEnv("libero_10", 0)
    libero_env.register_libero_envs()
    with pytest.raises(ImportError, match=r"robosuite 1\.4"):
        gym.make(libero_env.LIBERO_ENV_ID, suite="libero_10", task_id=1)
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "1.4.0" if name == "robosuite" else real_version(name))
    with pytest.raises(FileNotFoundError, match=r"scene assets folder .*assets.*Hugging Face"):
        check_libero_install("libero_10", 1)
    (fake_libero / "assets").mkdir()
    (fake_libero / "assets" / "scenes").mkdir()
    assert check_libero_install("libero_10", 1).name == TASKS[1]
    (fake_libero / "init_files" / "libero_10" / f"{TASKS[0]}.pruned_init").unlink()
    with pytest.raises(FileNotFoundError, match="initial states"):
        check_libero_install("libero_10", 0)
    with pytest.raises(ValueError, match="out of range"):
        check_libero_install("libero_10", 2)


def test_libero_not_installed(monkeypatch):
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "libero" else real_find_spec(name, *a))
    with pytest.raises(ImportError, match="'libero' package"):
        LiberoEnv("libero_10", 0)


def test_libero_state_keys():
    rng = np.random.default_rng(0)
    for quat in rng.normal(size=(20, 4)):
        expected = Rotation.from_quat(quat).as_rotvec()
        np.testing.assert_allclose(quat_to_axis_angle(quat), expected, atol=1e-9)
    raw = {
        "robot0_eef_pos": np.array([0.1, 0.2, 0.3]),
        "robot0_eef_quat": np.array([0.0, 0.0, 0.0, 1.0]),
        "robot0_gripper_qpos": np.array([0.04, -0.04]),
        "robot0_joint_pos": np.arange(7.0),
    }
    state = libero_state(raw)
    assert state.shape == (15,) and state.dtype == np.float32
    np.testing.assert_allclose(state, np.r_[0.1, 0.2, 0.3, 0, 0, 0, 0.04, -0.04, np.arange(7.0)], atol=1e-7)
    assert libero_state(raw, ["ee_states"]).shape == (6,)
    with pytest.raises(ValueError, match="Unknown LIBERO state keys"):
        libero_state(raw, ["ee_velocity"])
    assert libero_env.LIBERO_SUITES[-1] == "libero_10"


# ---------------------------------------------------------------------------------------------- end to end
def test_language_conditioned_pipeline_on_robosuite(tmp_path):
    pytest.importorskip("robosuite", reason="needs the 'robosuite' extra")
    pytest.importorskip("sentence_transformers", reason="needs the 'language' extra")
    from stable_baselines3.common.monitor import Monitor

    from sb3_extract.algos import PriorSAC
    from sb3_extract.envs.robosuite_data import generate_demos, load_robosuite_hdf5
    from sb3_extract.envs.robosuite_env import RobosuiteEnv
    from sb3_extract.language import MINILM_DIM, LanguageEmbedder, default_embedder
    from sb3_extract.library import SkillLibrary
    from sb3_extract.offline import ClusterConfig, embed_dataset, extract_skills, make_embedder
    from sb3_extract.offline.finetune import FinetuneConfig, finetune_library
    from sb3_extract.offline.pretrain import pretrain_library
    from sb3_extract.wrapper import SkillEnvWrapper

    instruction = "lift the red cube"
    generate_demos(tmp_path / "lift.hdf5", "Lift", n_demos=4, seed=0, instruction=instruction, max_steps=80)
    demos = load_robosuite_hdf5(tmp_path / "lift.hdf5")
    # three demos to pretrain on, the fourth as the "target task" demos to fine-tune on
    dataset, target = demos.subset([0, 1, 2]), demos.subset([3])
    try:
        assert {t.language for t in dataset} == {instruction}
        language = LanguageEmbedder(cache_path=tmp_path / "language.npz").embed([t.language for t in dataset])
        assert language.shape == (3, MINILM_DIM)

        # phase 1: skills from state differences (no image weights can be had offline)
        embeddings = embed_dataset(dataset, make_embedder("state"), progress=False)
        extraction = extract_skills(embeddings, ClusterConfig(n_skills=3, smoothing_window=3, n_init=1))
        config = tiny_config(epochs=1, max_len=10, obs_type="both", frame_stack=2, language_cond=True, device="cpu",
                             val_fraction=0.0)
        library = pretrain_library(
            dataset,
            extraction,
            config,
            tmp_path / "pretrain",
            language_embeddings=language,
            embedder={"name": "state", "kwargs": {"key": "observations"}},
        )
        assert library.config.cond_dim == MINILM_DIM
        assert sorted(library.obs_spec["keys"]) == ["image", "language", "state"]
        assert library.obs_spec["keys"]["image"]["shape"] == [6, 84, 84]

        # fine-tuning on target demos labelled by the saved clustering model
        ft_config = FinetuneConfig(epochs=1, **TINY_TRAINING, device="cpu", val_fraction=0.0)
        tuned = finetune_library(
            tmp_path / "pretrain" / "library", target, ft_config, tmp_path / "finetune", language_embeddings=language[:1]
        )
        assert tuned.config == library.config
    finally:
        demos.close()

    # RL: the env embeds the same instruction with the same model, so the decoder sees the training condition
    env = RobosuiteEnv("Lift", obs_keys=("image", "state", "language"), instruction=instruction, seed=0, max_episode_steps=60)
    np.testing.assert_allclose(env.language_embedding, language[0], atol=1e-6)
    assert default_embedder() is default_embedder()  # one model per process
    skill_env = SkillEnvWrapper(Monitor(env), SkillLibrary.load(tmp_path / "finetune" / "library"), cond_key="language")
    model = PriorSAC(
        "MultiInputSkillPolicy",
        skill_env,
        learning_starts=3,
        batch_size=4,
        buffer_size=100,
        seed=0,
        policy_kwargs=dict(net_arch=[16, 16]),
    )
    model.learn(total_timesteps=40)
    assert model.num_timesteps >= 40 and model._n_updates > 0
    sample = model.replay_buffer.observations
    assert sample["language"].shape[-1] == MINILM_DIM and sample["image"].dtype == np.uint8
    np.testing.assert_allclose(sample["language"][0, 0], language[0], atol=1e-6)
    obs, _ = skill_env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1 + library.z_dim,) and 0 <= action[0] < library.n_skills
    _, _, _, _, info = skill_env.step(action)
    assert 1 <= info["skill_steps"] <= 10
    skill_env.close()
