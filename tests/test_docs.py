"""The documentation site builds: ``mkdocs build --strict`` (mkdocs.yml at the repository root).

Warnings are errors, so a broken link or anchor between the pages, a page missing from the
nav, or a docstring of the API reference that mkdocstrings cannot parse (numpydoc style) fails
here. The docs packages come with the ``[test]`` extra.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_mkdocs_build_strict_passes(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    for page in ("index.html", "model/index.html", "results/index.html", "api/core/index.html"):
        assert (tmp_path / page).is_file(), page
    # the API reference rendered the docstrings, not an empty page
    assert "run_closed_loop" in (tmp_path / "api" / "sim" / "index.html").read_text()
