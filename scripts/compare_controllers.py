#!/usr/bin/env python
"""Thin twin of ``pm-mujoco compare``: every controller on every suite task and plant set.

Usage: ``python scripts/compare_controllers.py [--duration S] [--tasks ...] [--plants ...] [--out DIR]``
(the options of ``pm-mujoco compare --help``).
"""

from __future__ import annotations

import sys

from pm_mujoco.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["compare", *sys.argv[1:]]))
