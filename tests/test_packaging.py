"""What `pip install sb3-extract` gets: the wheel carries the package data the code reads (zoo configs, py.typed)."""

import configparser
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = "sb3_extract/zoo_configs/prior_sac.yml"
CONFIGS = ["sb3_extract/zoo_configs/prior_sac_libero.yml", "sb3_extract/zoo_configs/sac.yml"]
PACKAGE_DATA = ["sb3_extract/py.typed", CONFIG, *CONFIGS]


def test_package_data_declared():
    config = configparser.ConfigParser()
    config.read(ROOT / "setup.cfg")
    patterns = config["options.package_data"]["sb3_extract"].split()
    assert "zoo_configs/*.yml" in patterns and "py.typed" in patterns
    for name in PACKAGE_DATA:
        assert (ROOT / name).is_file(), name


def test_wheel_contains_package_data(tmp_path):
    """Build the wheel from a copy of the sources (about a second) and look inside."""
    setuptools = pytest.importorskip("setuptools")
    if tuple(int(part) for part in setuptools.__version__.split(".")[:2]) < (70, 1):
        pytest.importorskip("wheel")  # bdist_wheel moved into setuptools in 70.1
    source = tmp_path / "src"
    source.mkdir()
    for name in ("pyproject.toml", "setup.cfg", "README.md"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "sb3_extract", source / "sb3_extract", ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "dist"
    build = f"from setuptools import build_meta; print(build_meta.build_wheel({str(out)!r}))"
    result = subprocess.run([sys.executable, "-c", build], cwd=source, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "is absent from the `packages` configuration" not in result.stderr  # setuptools' package-data warning
    (wheel,) = out.glob("sb3_extract-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for name in PACKAGE_DATA:
            assert name in names, f"the wheel lacks {name}"
        assert archive.read(CONFIG) == (ROOT / CONFIG).read_bytes()
    assert not any(name.startswith("zoo_configs/") for name in names)  # the editable copy stays in the repository
