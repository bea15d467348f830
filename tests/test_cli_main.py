"""The ``pm-mujoco`` entry points: ``--version`` and ``python -m pm_mujoco``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import pm_mujoco
from pm_mujoco.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _python_m(*argv: str) -> subprocess.CompletedProcess:
    """``python -m <argv>`` with this checkout first on the path."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [sys.executable, "-m", *argv], capture_output=True, text=True, timeout=120, check=False, env=env, cwd=ROOT
    )


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"pm-mujoco {pm_mujoco.__version__}\n"


def test_python_m_pm_mujoco_is_the_command_line():
    proc = _python_m("pm_mujoco", "--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"pm-mujoco {pm_mujoco.__version__}\n"
    proc = _python_m("pm_mujoco", "rollout", "--rate", "300")
    assert proc.returncode == 2
    assert proc.stderr.startswith("pm-mujoco rollout: error:") and proc.stderr.count("\n") == 1


def test_python_m_pm_mujoco_without_a_command_exits_2():
    proc = _python_m("pm_mujoco")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
