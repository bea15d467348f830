#!/usr/bin/env python
"""Regenerate the figures and the generated tables committed under ``docs/``.

Usage: ``python scripts/make_docs_figures.py [--duration S] [--docs DIR]`` (default
10 s and ``docs/`` of this script's repository; about 10 s on 2 cores). Runs
:func:`pm_mujoco.jobs.reproduce.reproduce` into a temporary folder (PNG only) and copies

* ``figures/fig08_sine_comparison.png``  -> ``docs/sine_with_without_observer.png``
* ``figures/fig15_100hz_finding.png``    -> ``docs/100hz_finding.png``
* ``figures/fig18_rig_sine_comparison.png`` -> ``docs/rig_sine_comparison.png``
* ``figures/fig20_rig_disturbance_sine.png`` -> ``docs/rig_disturbance.png``

writes ``docs/results_table.md`` (the headline tables of ``REPORT.md``), and replaces the
generated tables of the pages in :data:`PAGE_TABLES`: the table and ratios line of
``docs/results.md`` (the ideal loop) and ``docs/rig.md`` (the rig profile), and the table of
``docs/margins.md`` (``pm-mujoco margins``); nothing else of the pages changes. The full output
of ``pm-mujoco reproduce`` goes to the git-ignored ``results/``.
``tests/test_readme_claims.py`` checks that the committed tables equal regenerated ones.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from pm_mujoco.jobs.reproduce import headline_markdown, reproduce
from pm_mujoco.jobs.reproduce.tables import ratios_text

#: Figure of the job -> file name under docs/.
DOCS_FIGURES = {
    "fig08_sine_comparison": "sine_with_without_observer.png",
    "fig15_100hz_finding": "100hz_finding.png",
    "fig18_rig_sine_comparison": "rig_sine_comparison.png",
    "fig20_rig_disturbance_sine": "rig_disturbance.png",
}

#: Page under docs/ -> the ``## `` section whose table this script generates.
PAGE_TABLES = {
    "results.md": "Headline result",
    "rig.md": "Results on the rig",
    "margins.md": "The shipped presets",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time per run [s] (default 10)")
    root = Path(__file__).resolve().parent.parent
    parser.add_argument("--docs", type=Path, default=root / "docs", help="docs folder")
    args = parser.parse_args(argv)
    args.docs.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="pm-mujoco-docs-") as tmp:
        summary = reproduce(tmp, args.duration, formats=("png",))
        for name, target in DOCS_FIGURES.items():
            shutil.copyfile(summary.figures[name][0], args.docs / target)
            print(args.docs / target)
    table = args.docs / "results_table.md"
    table.write_text(results_table_text(summary.table_rows, summary.settings))
    print(table)
    for name in PAGE_TABLES:
        page = args.docs / name
        page.write_text(page_with_tables(name, page.read_text(), summary.table_rows, summary.margins_table))
        print(page)
    return 0


def _replace_in_section(lines: list[str], title: str, table: str, ratios: str | None = None) -> list[str]:
    """``lines`` with the last table of section ``## title`` replaced by ``table`` (and its line
    starting "Sine RMS relative to NDOBC" by ``ratios``)."""
    try:
        start = lines.index(f"## {title}")
    except ValueError:
        raise ValueError(f"no '## {title}' section") from None
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    rows = [i for i in range(start + 1, end) if lines[i].startswith("|")]
    if not rows:
        raise ValueError(f"the '{title}' section holds no table")
    first = rows[-1]
    while first - 1 in rows:  # the last run of table lines
        first -= 1
    out = [*lines[:first], *table.split("\n"), *lines[rows[-1] + 1 :]]
    if ratios is not None:
        shift = len(table.split("\n")) - (rows[-1] + 1 - first)
        hits = [i for i in range(start + 1, end + shift) if out[i].startswith("Sine RMS relative to NDOBC")]
        if len(hits) != 1:
            raise ValueError(f"the '{title}' section must hold one 'Sine RMS relative to NDOBC' line")
        out[hits[0]] = ratios
    return out


def page_with_tables(name: str, text: str, rows: list[dict], margins_table: str | None = None) -> str:
    """``text`` (the page ``docs/<name>`` of :data:`PAGE_TABLES`) with its generated table replaced:
    the ideal-loop table and ratios (``results.md``), the rig table and ratios (``rig.md``), both
    from :func:`headline_markdown` of ``rows``, or ``margins_table`` (``margins.md``; ``None``
    leaves that page unchanged).

    Raises
    ------
    ValueError
        If ``name`` is not a page of :data:`PAGE_TABLES`, or its section, table or ratios line is missing.
    """
    if name not in PAGE_TABLES:
        raise ValueError(f"Parameter `name`: must be one of {', '.join(PAGE_TABLES)}, got {name!r}")
    title = PAGE_TABLES[name]
    lines = text.split("\n")
    parts = headline_markdown(rows).split("\n\n")
    if name == "results.md":
        lines = _replace_in_section(lines, title, parts[1], ratios_text(rows, "seed"))
    elif name == "rig.md":
        lines = _replace_in_section(lines, title, parts[4], ratios_text(rows, "rig"))
    elif margins_table is not None:
        lines = _replace_in_section(lines, title, margins_table)
    return "\n".join(lines)


def results_table_text(rows: list[dict], settings: dict) -> str:
    """The text of ``docs/results_table.md``: a short header and :func:`headline_markdown` of ``rows``.

    ``settings`` needs ``duration_s``, ``coulomb_friction_n``, ``viscous_friction_ns_per_m`` and
    ``versions["mujoco"]`` (as in :attr:`pm_mujoco.jobs.reproduce.ReproduceSummary.settings`).
    ``tests/test_readme_claims.py`` compares the committed file with this text.
    """
    s = settings
    return (
        "<!-- Generated by `python scripts/make_docs_figures.py`; do not edit by hand. -->\n\n"
        f"Results of `pm-mujoco reproduce` ({s['duration_s']:g} s runs, friction Coulomb "
        f"{s['coulomb_friction_n']:g} N + viscous {s['viscous_friction_ns_per_m']:g} N*s/m, "
        f"MuJoCo {s['versions']['mujoco']}). RMS, max and settling in the sense of "
        "`pm_mujoco/core/metrics.py`; the spectral radius is that of the sampled-data loop at a 15 mm hold "
        "(< 1 stable).\n\n" + headline_markdown(rows) + "\n"
    )


if __name__ == "__main__":
    sys.exit(main())
