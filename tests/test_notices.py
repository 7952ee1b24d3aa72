"""Our commands drop gymnasium-robotics' Adroit reward notice (printed at its import), and nothing else."""

import importlib.metadata
import os
import subprocess
import sys
import textwrap

import pytest
import yaml

from sb3_extract._notices import ADROIT_NOTICE_START, ENV_VAR

pytest.importorskip("gymnasium_robotics")
farama_notifications = pytest.importorskip("farama_notifications")

ROBOTICS_VERSION = importlib.metadata.version("gymnasium-robotics")
NOTICE = farama_notifications.notifications.get("gymnasium_robotics", {}).get(ROBOTICS_VERSION)


def run_python(script: str, *args: str) -> subprocess.CompletedProcess:
    # a fresh process, without the variable an entry point run in this one (zoo.main in other tests) has set
    env = {key: value for key, value in os.environ.items() if key != ENV_VAR}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script), *args], capture_output=True, text=True,
                          timeout=300, env=env)


IMPORT_THE_KITCHEN = """
    import importlib, multiprocessing, sys, warnings
    {setup}
    import sb3_extract.envs.kitchen  # imports gymnasium_robotics
    warnings.warn("another warning")
    print("other output", file=sys.stderr)
    if {worker}:  # a worker process, started as dataset generation starts them, imports the kitchen afresh
        worker = multiprocessing.get_context("spawn").Process(target=importlib.import_module, args=(sys.argv[1],))
        worker.start()
        worker.join()
        assert worker.exitcode == 0
"""
QUIET = "from sb3_extract._notices import quiet_entry_point; quiet_entry_point()"


@pytest.mark.skipif(NOTICE is None, reason=f"gymnasium-robotics {ROBOTICS_VERSION} prints no notice")
def test_notice_printed_without_our_entry_point():
    assert NOTICE.startswith(ADROIT_NOTICE_START)  # the text we match is still the one printed
    result = run_python(IMPORT_THE_KITCHEN.format(setup="pass", worker=False))
    assert result.returncode == 0, result.stderr
    assert result.stderr.count(ADROIT_NOTICE_START) == 1  # importing sb3-extract as a library changes nothing


def test_entry_point_silences_only_the_notice():
    result = run_python(IMPORT_THE_KITCHEN.format(setup=QUIET, worker=True), "sb3_extract.envs.kitchen")
    assert result.returncode == 0, result.stderr
    assert ADROIT_NOTICE_START not in result.stderr  # in the process and in its spawned worker
    assert "UserWarning: another warning" in result.stderr and "other output" in result.stderr

    # a different gymnasium-robotics notification still prints
    different = (f"import farama_notifications; farama_notifications.notifications.setdefault('gymnasium_robotics', {{}})"
                 f"[{ROBOTICS_VERSION!r}] = 'A different notice'; {QUIET}")
    result = run_python(IMPORT_THE_KITCHEN.format(setup=different, worker=False))
    assert result.returncode == 0, result.stderr
    assert "A different notice" in result.stderr and "UserWarning: another warning" in result.stderr
    assert ADROIT_NOTICE_START not in result.stderr


def test_zoo_command_is_quiet(tmp_path):
    """`python -m sb3_extract.zoo train` with a library for another env: it makes the kitchen env, then stops."""
    pytest.importorskip("rl_zoo3")
    from sb3_extract import zoo
    from sb3_extract.testing import PointGoalEnv, make_tiny_library

    point = PointGoalEnv()
    library = make_tiny_library(point.observation_space, point.action_space).save(tmp_path / "library")
    table = yaml.safe_load((zoo.CONFIG_DIR / "prior_sac.yml").read_text())
    table["sb3_extract/KitchenMKBL-v0"]["env_wrapper"][0]["sb3_extract.SkillEnvWrapper"]["library"] = str(library)
    (tmp_path / "conf.yml").write_text(yaml.safe_dump(table))
    result = subprocess.run([sys.executable, "-m", "sb3_extract.zoo", "train", "--env", "sb3_extract/KitchenMKBL-v0",
                             "-conf", str(tmp_path / "conf.yml")], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 2 and "does not fit sb3_extract/KitchenMKBL-v0" in result.stderr  # the env was made
    assert ADROIT_NOTICE_START not in result.stderr
