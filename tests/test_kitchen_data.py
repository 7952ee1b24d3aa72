import json

import minari
import numpy as np
import pytest

from sb3_extract.envs.kitchen import ALL_SUBTASKS, SIM_STATE_SPEC, TARGET_TASKS, KitchenTaskEnv
from sb3_extract.envs.kitchen_data import (
    DATASET_ORDERS,
    check_orders,
    default_dataset_path,
    generate_episode,
    generate_kitchen_dataset,
    load_kitchen_dataset,
)

INFO_KEYS = {"sim_state", "tasks_completed", "subtask", "is_success"}


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    # two short episodes through the process pool, stored under a Minari id in a private root
    root = tmp_path_factory.mktemp("minari")
    mp = pytest.MonkeyPatch()
    mp.setenv("MINARI_DATASETS_PATH", str(root))
    path = generate_kitchen_dataset("sb3_extract/kitchen-test-v0", episodes=2, seed=7, workers=2, max_steps=40)
    yield path
    mp.undo()


def test_round_trip_through_minari_load_dataset(tiny_dataset):
    dataset = minari.load_dataset("sb3_extract/kitchen-test-v0")
    assert dataset.total_episodes == 2 and dataset.total_steps == 80
    for episode in dataset.iterate_episodes():
        assert episode.observations.shape == (41, 59) and episode.actions.shape == (40, 9)
        assert set(episode.infos) == INFO_KEYS
        assert episode.infos["sim_state"].dtype == np.float64 and episode.infos["sim_state"].shape == (41, 396)
        assert np.all(np.abs(episode.actions) <= 1.0)
        assert episode.truncations[-1] and not episode.terminations.any()  # 40 steps finish no 4-subtask chain
    # the recorded simulator state is the observed one: qpos = obs[0:9] ++ obs[18:39] (up to observation noise)
    env = KitchenTaskEnv()
    state = dataset[0].infos["sim_state"][5]
    env.set_sim_state(state)
    qpos = env.data.qpos
    obs = dataset[0].observations[5]
    np.testing.assert_allclose(np.concatenate([obs[0:9], obs[18:39]]), qpos, atol=0.02)
    assert tiny_dataset.name == "kitchen-test-v0" and (tiny_dataset / "generation.json").is_file()
    assert json.loads((tiny_dataset / "generation.json").read_text())["episodes"] == 2


def test_pool_matches_in_process_episode(tiny_dataset):
    # one seed per episode: the same data whatever the number of workers
    dataset = load_kitchen_dataset(tiny_dataset)
    ep = generate_episode(1, 7, DATASET_ORDERS[1], max_steps=40)
    np.testing.assert_array_equal(ep["actions"], dataset[1].actions)
    assert ep["infos"]["subtask"][0] == ALL_SUBTASKS.index(DATASET_ORDERS[1][0])


def test_bad_paths(tmp_path, tiny_dataset):
    not_minari = tmp_path / "junk"
    not_minari.mkdir()
    (not_minari / "file.txt").write_text("hello")
    with pytest.raises(ValueError, match="not a Minari dataset"):
        load_kitchen_dataset(not_minari)
    with pytest.raises(FileNotFoundError):
        load_kitchen_dataset(tmp_path / "missing")
    with pytest.raises(FileExistsError):
        generate_kitchen_dataset(tiny_dataset, episodes=1)


def test_non_kitchen_dataset_is_rejected(tmp_path, monkeypatch):
    from minari.data_collector.episode_buffer import EpisodeBuffer

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    buffer = EpisodeBuffer(
        observations=np.zeros((3, 4)),
        actions=np.zeros(2, dtype=np.int64),
        rewards=np.zeros(2),
        terminations=np.array([False, True]),
        truncations=np.array([False, False]),
    )
    minari.create_dataset_from_buffers("test/cartpole-v0", [buffer], env="CartPole-v1")
    with pytest.raises(ValueError, match="not a Franka Kitchen"):
        load_kitchen_dataset(tmp_path / "test" / "cartpole-v0")


def test_orders_recombine_the_target_without_containing_it():
    check_orders(DATASET_ORDERS)
    assert TARGET_TASKS not in DATASET_ORDERS
    with pytest.raises(ValueError, match="must not contain"):
        check_orders(DATASET_ORDERS + (TARGET_TASKS,))
    with pytest.raises(ValueError, match="appear in no dataset order"):
        check_orders([("kettle", "light switch", "slide cabinet", "hinge cabinet")])


def test_default_path_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("SB3_EXTRACT_DATA", str(tmp_path))
    assert default_dataset_path() == tmp_path / "kitchen-scripted-v0"
    assert SIM_STATE_SPEC is not None
