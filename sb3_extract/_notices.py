"""Silence gymnasium-robotics' Adroit reward notice in sb3-extract's own commands, and nothing else.

gymnasium-robotics 1.2.1 to 1.4.2 tell every program that imports them that the ``AdroitHand*Dense-v1`` rewards
changed. The notice is not a warning: ``gymnasium_robotics/__init__.py`` looks up
``farama_notifications.notifications["gymnasium_robotics"][__version__]`` and ``print``-s it to stderr, so no
``warnings`` filter can catch it (and filtering stderr would hide other output). Our commands never make Adroit envs.
Before gymnasium-robotics is imported, :func:`silence_adroit_notice` deletes from that table the entries whose text
is this notice; any other notification of any Farama package still prints, and no warning is touched.

The entry points (``sb3-extract``, ``python -m sb3_extract.zoo``) call :func:`quiet_entry_point`, which also sets
:data:`ENV_VAR` so that the worker processes they start (dataset generation, ``SubprocVecEnv``), which import
gymnasium-robotics afresh through :mod:`sb3_extract.envs.kitchen`, drop it too. Importing sb3-extract as a library
changes nothing.
"""

from __future__ import annotations

import os

#: set to ``"1"`` by the entry points; read by :mod:`sb3_extract.envs.kitchen` before it imports gymnasium-robotics
ENV_VAR = "SB3_EXTRACT_QUIET_ADROIT_NOTICE"
#: how the notice begins (the full text is ``farama_notifications.GYMNASIUM_ROBOTICS_ADROIT_WARNING``)
ADROIT_NOTICE_START = (
    "AdroitHandRelocateDense-v1, AdroitHandHammerDense-v1, AdroitHandDoorDense-v1 environment's reward functions were "
    "updated"
)


def silence_adroit_notice() -> int:
    """Remove the Adroit reward notice from ``farama_notifications``; return the number of entries removed.

    Has an effect only before ``gymnasium_robotics`` is first imported in this process (it prints at import).
    """
    try:
        from farama_notifications import notifications
    except ImportError:  # gymnasium-robotics prints nothing without it
        return 0
    table = notifications.get("gymnasium_robotics") if isinstance(notifications, dict) else None
    if not isinstance(table, dict):
        return 0
    stale = [version for version, text in table.items() if isinstance(text, str) and text.startswith(ADROIT_NOTICE_START)]
    for version in stale:
        del table[version]
    return len(stale)


def quiet_entry_point() -> None:
    """For sb3-extract's command-line entry points: silence the notice here and in the processes started from here."""
    os.environ[ENV_VAR] = "1"
    silence_adroit_notice()


def silence_if_requested() -> None:
    """Silence the notice when an entry point asked for it (through :data:`ENV_VAR`), e.g. in a worker process."""
    if os.environ.get(ENV_VAR) == "1":
        silence_adroit_notice()
