import numpy as np
import pytest

from sb3_extract.envs.kitchen import KitchenTaskEnv, make_kitchen_env, render_states
from sb3_extract.envs.pixels import KitchenPixelObservation


def test_channels_first_stacked_frames_match_re_rendered_states():
    env = make_kitchen_env(pixels=True, image_size=32, frame_stack=2)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == (6, 32, 32) and obs.dtype == np.uint8
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[:3], obs[3:])  # the stack starts with copies of the first frame
    obs, *_ = env.step(np.full(9, 0.8))
    state = env.unwrapped.get_sim_state()
    assert not np.array_equal(obs[:3], obs[3:])  # the arm moved
    # re-rendering the recorded state gives exactly the online frame (mj_forward before both)
    frame = render_states(state[None], width=32, height=32)
    assert frame.shape == (1, 32, 32, 3)
    np.testing.assert_array_equal(frame[0], np.transpose(obs[3:], (1, 2, 0)))
    env.close()


def test_keep_state_dict():
    env = KitchenPixelObservation(KitchenTaskEnv(), width=16, height=16, keep_state=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"image", "state"} and obs["image"].shape == (3, 16, 16) and obs["state"].shape == (59,)
    env.close()


def test_bad_states_raise():
    with pytest.raises(ValueError):
        render_states(np.zeros((1, 5)))
