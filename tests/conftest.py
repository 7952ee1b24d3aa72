import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
import torch as th  # noqa: E402

th.set_num_threads(1)


@pytest.fixture
def tmp_library_dir(tmp_path):
    return tmp_path / "library"
