"""``REPORT.md`` of ``pm-mujoco reproduce``: what was run, the seed's open assumptions, the results.

:func:`report_markdown` builds the text from the rows of
:mod:`pm_mujoco.jobs.reproduce.running`, the job's settings, the tables of
:mod:`pm_mujoco.jobs.reproduce.tables` and the figure files of :mod:`pm_mujoco.jobs.reproduce.figures`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from pm_mujoco.core import metrics as metrics_module
from pm_mujoco.jobs.reproduce.figures import FIGURES
from pm_mujoco.jobs.reproduce.running import find_row
from pm_mujoco.jobs.reproduce.scenarios import FAST_RATE_HZ, SEED_RATE_HZ
from pm_mujoco.jobs.reproduce.tables import (
    fmt,
    friction_markdown,
    headline_markdown,
    metrics_markdown,
    realistic_markdown,
)

__all__ = ["report_markdown"]


def _metric_definitions() -> str:
    doc = metrics_module.__doc__ or ""
    start = doc.find("Definitions\n-----------")
    end = doc.find(":meth:`TrackingMetrics.to_dict`")
    if start < 0:
        return "See `pm_mujoco/core/metrics.py`."
    body = doc[start + len("Definitions\n-----------") : end if end > 0 else None].strip("\n")
    lines = []
    for line in body.splitlines():
        if line and not line.startswith(" "):
            lines.append(f"- {line}:")
        elif line.strip():
            lines.append(f"  {line.strip()}")
    return "\n".join(lines)


def _paper_100hz_summary(rows: Sequence[dict]) -> str:
    runs = [r for r in rows if r["preset"] == "paper" and r["rate_hz"] == SEED_RATE_HZ]
    bad = [r for r in runs if r["diverged"]]
    if not runs:
        return "not run"
    if len(bad) == len(runs):
        times = ", ".join(f"{fmt(r['divergence_time_s'])} s" for r in bad)
        return f"all {len(runs)} runs of those gains at 100 Hz hit the safety stop ({times})"
    return f"{len(bad)} of {len(runs)} runs of those gains at 100 Hz hit the safety stop"


def _fast_status(rows: Sequence[dict], controller: str) -> str:
    fast = [
        r for r in rows if r["controller"] == controller and r["preset"] == "paper" and r["rate_hz"] == FAST_RATE_HZ
    ]
    bad = [r["reference"] for r in fast if r["diverged"]]
    return "no run diverged" if not bad else f"the {', '.join(bad)} run(s) still diverged"


def _finding_text(rows: Sequence[dict]) -> str:
    out = []
    for c, name in (("ndobc", "With the observer"), ("ndobc-no-observer", "Without the observer")):
        slow = find_row(rows, controller=c, preset="paper", plant="C", rate_hz=SEED_RATE_HZ)
        fast = find_row(rows, controller=c, preset="paper", plant="C", rate_hz=FAST_RATE_HZ)
        ours = find_row(rows, controller=c, preset="100hz", plant="C", rate_hz=SEED_RATE_HZ)
        if not (slow and fast and ours):
            continue
        div = [
            f"{r['reference']} at {fmt(r['divergence_time_s'])} s"
            for r in rows
            if r["controller"] == c and r["preset"] == "paper" and r["rate_hz"] == SEED_RATE_HZ and r["diverged"]
        ]
        out.append(
            f"{name}, the seed's gains give a sampled-data spectral radius of "
            f"{fmt(slow['spectral_radius'])} at {SEED_RATE_HZ:g} Hz"
            + (f" and the runs hit the safety stop ({', '.join(div)})" if div else " but the runs did not diverge")
            + f"; at {FAST_RATE_HZ:g} Hz the radius is {fmt(fast['spectral_radius'])} and "
            + _fast_status(rows, c)
            + "; "
            f"the `100hz` preset at {SEED_RATE_HZ:g} Hz has {fmt(ours['spectral_radius'])}."
        )
    out.append(
        "The seed's continuous-time design places a closed-loop pole near -886 rad/s, far beyond what a "
        "10 ms zero-order hold can follow; the paper gains therefore need a fast loop, or gains designed for "
        "100 Hz."
    )
    return " ".join(out)


def _observer_text(rows: Sequence[dict]) -> str:
    slow = find_row(rows, controller="ndobc", preset="100hz", plant="C", reference="sine", rate_hz=SEED_RATE_HZ)
    fast = find_row(rows, controller="ndobc", preset="paper", plant="C", reference="sine", rate_hz=FAST_RATE_HZ)
    if not slow or not fast or slow["observer_error_rms_n"] is None or fast["observer_error_rms_n"] is None:
        return ""
    return (
        "The estimate follows the friction switches and the model error of C1/C2, but on the sine it departs "
        "from `w` where the speed peaks: the observer sees the state only at the samples, while the spring "
        "force changes during each hold (about K(P)*xd*T/2). The gap shrinks at a faster rate: on the "
        f"sine, plant C, ŵ − w RMS is {fmt(slow['observer_error_rms_n'])} N at {SEED_RATE_HZ:g} Hz "
        f"(`100hz` preset) against {fmt(fast['observer_error_rms_n'])} N at {FAST_RATE_HZ:g} Hz "
        "(paper gains)."
    )


def _rig_text(settings: dict, margins_table: str | None, first: dict) -> list[str]:
    """The section on the rig profile: what it is, the start, the controllers, the margins."""
    rig = settings.get("rig", {})
    figs = ", ".join(
        f"[{n}]({first[n]})"
        for n in (
            "fig17_rig_step_comparison",
            "fig18_rig_sine_comparison",
            "fig19_rig_measured_position",
            "fig20_rig_disturbance_sine",
            "fig21_rig_pressure_sine",
        )
        if n in first
    )
    lines = [
        "## The rig profile",
        "",
        "The seed's loop is ideal: the controller reads MuJoCo's exact state and its pressure acts at once. "
        "The rig scenarios (group `rig`, `pm_mujoco/core/rig_profile.py`) add what a laboratory rig has: no velocity "
        f"sensor, a {rig.get('encoder_resolution_m', 0) * 1e6:g} um encoder, "
        f"{rig.get('position_noise_std_m', 0) * 1e6:g} um white position noise (seed "
        f"{rig.get('sensor_seed', 0)}), a delay of {rig.get('delay_samples', 0)} control sample on the "
        f"position, a {rig.get('valve_time_constant_s', 0) * 1e3:g} ms first-order lag of the chamber "
        "pressure behind the valve (read by a pressure transducer: the controllers are told the mean "
        "chamber pressure of each hold), and a start at rest at the static equilibrium of the initial "
        "pressure, valve state included (the controller model's holding pressure at 0 mm; each plant "
        "starts where that pressure balances it).",
        "",
        "**The start.** The ideal profile keeps the seed's start (at rest at 0 mm with the valve at "
        "0 Pa, not an equilibrium: the net force there is -111 N), so its results are unchanged; the "
        "start columns of the headline show what that start costs. The rig profile starts at "
        "equilibrium, and its controllers fade from where the mass is to the reference over 0.5 s "
        "(NDOBC) or 0.3 s (the PIDs) "
        "(a soft start: no jump, no bang-bang).",
        "",
        "**The controllers.** Every rig controller runs behind one estimator "
        "(`controllers/estimator.py`): an extended state observer of position, velocity and lumped "
        "disturbance on the controller's model, run in the measurement's delayed time and predicted over "
        "the delay with the pressures of the holds since. NDOBC (`rig`) is eq. 24 with the estimator's "
        "state and disturbance estimate and `H1` on the reference (`controllers/estimated.py`); the PIDs "
        "get the estimator's position and velocity only. All get the same valve-lag lead. "
        "Figures: " + figs + ".",
        "",
    ]
    if margins_table:
        lines += [
            "## Robustness margins",
            "",
            "Each shipped preset on C, C1 and C2, one knob at a time from the preset's own profile "
            "(`pm-mujoco margins`, `pm_mujoco/design/margins.py`): the largest position delay and valve lag with "
            "a sampled-data spectral radius below 1 at 2, 15 and 30 mm, and the largest position noise "
            "with which the sine runs without a safety stop. On the seed's physics; `pm-mujoco margins "
            "--physics realistic` gives the rig presets' margins on the chamber and hysteresis (about half a "
            "minute, so not part of this run).",
            "",
            margins_table,
            "",
        ]
    return lines


def _realistic_text(settings: dict, rows: Sequence[dict], first: dict) -> list[str]:
    """The sections on the realistic physics and on friction in the controller's model."""
    figs = ", ".join(f"[{n}]({first[n]})" for n in ("fig22_realistic_step", "fig23_realistic_sine") if n in first)
    physics = settings.get("realistic_physics", "realistic")
    parts = {
        "realistic": "a pressure regulator (the command is its set point) filling and venting the muscle's "
        "chamber through an ISO 6358 valve, the chamber's volume changing with the contraction, and a "
        "rate-independent hysteresis of the muscle force",
        "chamber": "a pressure regulator (the command is its set point) filling and venting the muscle's "
        "chamber through an ISO 6358 valve, without the force hysteresis",
    }[physics]
    lines = [
        "## Realistic physics",
        "",
        f"NDOBC, the fair PID and ADRC, each with its `rig` preset on the rig profile, on the `{physics}` physics "
        f"profile (`pm_mujoco/core/physics.py`): {parts}. The chamber replaces the rig's 10 ms valve lag; the "
        "observers are told the mean chamber pressure of each hold. The runs are "
        f"{settings.get('realistic_duration_s', 0):g} s long (the chamber is stepped at the physics rate; "
        "all 18 in one batch), metrics over t >= 1 s as everywhere; no spectral radius in this table "
        "(`pm-mujoco margins --physics realistic` gives the rig presets' radii on it). "
        "The last column is the same controller on the rig profile with "
        "the seed's physics (ADRC is not in the rig group: a dash).",
        "",
        realistic_markdown(rows),
        "",
        "Figures (tracking error and chamber pressure against time): " + (figs or "not drawn") + ".",
        "",
        "## Friction in the controller's model",
        "",
        "`--friction-comp` (`controllers.presets.make_controller(..., friction=True)`: Coulomb with a smooth "
        "sign of the reference velocity plus viscous, set C's 2 N and 5 N*s/m) is off by default, so the "
        "paper's results above stand. With it, on the ideal loop, the sine:",
        "",
        friction_markdown(rows),
        "",
    ]
    return lines


def report_markdown(
    rows: Sequence[dict],
    settings: dict,
    figures: dict[str, list[Path]],
    out: Path,
    margins_table: str | None = None,
) -> str:
    """The text of ``REPORT.md``.

    Parameters
    ----------
    rows : sequence of dict
        The rows of every scenario, with ``"_metrics"``.
    settings : dict
        The JSON ``settings`` object.
    figures : dict of str to list of Path
        Figure name -> its files; linked relative to ``out``.
    out : Path
        The output folder of the job (where ``REPORT.md`` goes).
    margins_table : str, optional
        The Markdown table of :func:`pm_mujoco.design.margins.format_table`.
    """
    s = settings
    presets_txt = "; ".join(
        f"`{name}`: " + ", ".join(f"{k} = {v:g}" for k, v in g.items()) for name, g in s["ndobc_presets"].items()
    )
    pid_txt = ", ".join(f"{k} = {v:g}" for k, v in s["pid_gains"].items())
    n_seed = sum(r["group"] == "seed" for r in rows)
    n_rig = sum(r["group"] == "rig" for r in rows)
    n_find = sum(r["group"] == "100hz-finding" for r in rows)
    n_real = sum(r["group"] == "realistic" for r in rows)
    n_fric = sum(r["group"] == "friction" for r in rows)
    diverged = [r for r in rows if r["diverged"]]
    fig_lines = []
    for name, paths in figures.items():
        links = ", ".join(f"[{p.suffix[1:]}]({p.relative_to(out).as_posix()})" for p in paths)
        fig_lines.append(f"- **{name}**: {FIGURES[name]} ({links})")
    first = {name: paths[0].relative_to(out).as_posix() for name, paths in figures.items()}
    lines = [
        "# pm-mujoco: reproduction of the seed's Section 5",
        "",
        "Seed: *Nonlinear Disturbance Observer Based Robust Tracking Control of Pneumatic Muscle* (2014).",
        f"Generated by `pm-mujoco reproduce` on {s['machine']['cpu_count']} CPU(s), "
        f"Python {s['versions']['python']}, MuJoCo {s['versions']['mujoco']}; the job's wall-clock times "
        "are in [timing.json](timing.json), the only output that depends on them.",
        "",
        "## What was run",
        "",
        f"- **Seed scenarios ({n_seed} runs):** controllers NDOBC with observer and NDOBC without observer "
        "(both the `100hz` preset), the PID around the inverse-model feedforward NDOBC has (`pid`, the "
        "fair comparison) and the plain PID with a constant holding-pressure bias (`pid-plain`), each "
        "against plants C, C1 and C2, on the step and the sine; "
        f"{s['control_rate_hz']:g} Hz control. Figures 2-10 of the seed.",
        f"- **Rig scenarios ({n_rig} runs):** the same four controllers with their `rig` presets on the rig "
        "profile (see below).",
        f"- **The 100 Hz finding ({n_find} runs):** the seed's gains (`paper` preset), with and without the "
        f"observer, on plant C, both references, at {s['control_rate_hz']:g} Hz and at "
        f"{s['fast_rate_hz']:g} Hz, "
        "compared with the `100hz` preset at 100 Hz (the seed-scenario rows on plant C).",
        f"- **Realistic physics ({n_real} runs):** NDOBC, the fair PID and ADRC with their `rig` presets on the "
        "rig profile with a regulated chamber and force hysteresis (see below).",
        f"- **Friction in the controller's model ({n_fric} runs):** NDOBC (`100hz`) and the fair PID on the sine "
        "with `friction=True`, against the seed scenarios without.",
        f"- Every run: {s['duration_s']:g} s simulated (the realistic physics: "
        f"{s.get('realistic_duration_s', s['duration_s']):g} s), starting {s['initial_state']}; "
        "the true lumped disturbance recorded alongside the observer's estimate.",
        f"- References: step = {s['references']['step']}; sine = {s['references']['sine']}.",
        f"- Runs that hit the safety stop: {len(diverged)}"
        + (
            " (" + ", ".join(f"`{r['scenario']}` at {fmt(r['divergence_time_s'])} s" for r in diverged) + ")"
            if diverged
            else ""
        )
        + ".",
        "",
        "## Assumptions the seed leaves open",
        "",
        "| question | the seed | here |",
        "|---|---|---|",
        '| friction (the seed\'s only named disturbance) | "Coulomb and viscous friction", no values | '
        f"Coulomb {s['coulomb_friction_n']:g} N (joint `frictionloss`), viscous "
        f"{s['viscous_friction_ns_per_m']:g} N*s/m (joint `damping`); `PlantConfig` parameters |",
        "| observer gains c1, c2 | not given | " + presets_txt + " (`controllers/presets.py`; c1 in N/m, "
        "c2 in N*s/m, observer time constant M/c2) |",
        "| controller gains at 100 Hz | K = 700 N*s/m, Kp = 500 N/m | "
        + _paper_100hz_summary(rows)
        + " (see the finding below); the seed scenarios use the `100hz` preset |",
        f"| PID gains | not given | {pid_txt} (kp in Pa/m, ki in Pa/(m*s), kd in Pa*s/m) |",
        "| which set the plant uses, which the controller | Table 1 gives C, C1 = 0.9*C, C2 = 1.1*C | "
        f"the controller's model is always set {s['controller_model']}; the plant is C, C1 or C2 "
        "(all six coefficients scaled together) |",
        "| inflation against deflation damping | one B set | the same B for both |",
        '| control rate | "simulation interval 10 ms" | the controller samples at '
        f"{s['control_rate_hz']:g} Hz and holds its pressure (zero-order hold); the observer is "
        "integrated by forward Euler at that rate |",
        f"| physics step | not given (MATLAB/Simulink) | {s['timestep_s'] * 1e3:g} ms, MuJoCo {s['integrator']} |",
        f"| pressure limits, valve | not given | applied pressure clamped to "
        f"{s['pressure_min_pa'] / 1e3:g}..{s['pressure_max_pa'] / 1e3:g} kPa; valve lag "
        f"{s['valve_time_constant_s']:g} s (pressure follows the command); tension-only "
        f"{'on' if s['tension_only'] else 'off'} |",
        f"| initial state | not given | {s['initial_state']}; observer estimate 0 at t = 0 |",
        "| failure | not discussed | a run that reaches an end stop (within 0.5 mm of -10 mm / +50 mm), goes "
        "non-finite or triggers a MuJoCo warning is stopped and reported as diverged (a rig's safety stop); "
        "its metrics are left empty |",
        f"| metrics window | not given | t >= {s['t_start_s']:g} s |",
        "",
        "The *true lumped disturbance* `w` [N] is what the controller's model (set C) does not explain: "
        "the plant's muscle force minus the model's at the same pressure and state, plus viscous and Coulomb "
        "friction and any end-stop force (`run_closed_loop(record_true_disturbance=True)`). The observer is "
        "designed so that `d(w_hat)/dt = (c2/M)*(w - w_hat)`.",
        "",
        "The *spectral radius* is that of the closed loop linearised over one control period at a constant "
        f"{s['stability_reference_m'] * 1e3:g} mm reference, on the row's plant and rate, with Coulomb "
        "friction left out (`pm_mujoco.design.stability.sampled_data_stability`): below 1 the sampled-data loop "
        "is locally stable.",
        "",
        "## Headline",
        "",
        headline_markdown(rows),
        "",
        f"![NDOBC with and without observer, sine]({first.get('fig08_sine_comparison', '')})",
        "",
        f"![The 100 Hz finding]({first.get('fig15_100hz_finding', '')})",
        "",
        "## The 100 Hz finding",
        "",
        _finding_text(rows),
        "",
        "Figures: "
        + ", ".join(
            f"[{n}]({first[n]})" for n in ("fig15_100hz_finding", "fig16_100hz_finding_no_observer") if n in first
        )
        + ".",
        "",
        *_rig_text(s, margins_table, first),
        *_realistic_text(s, rows, first),
        "## What the seed claims but does not show",
        "",
        "- **Control effort:** the pressure of every run, "
        + ", ".join(f"[{n}]({first[n]})" for n in ("fig11_pressure_step", "fig12_pressure_sine") if n in first)
        + "; the table gives its range and RMS rate over the window.",
        "- **The observer's estimate against the true lumped disturbance:** "
        + ", ".join(f"[{n}]({first[n]})" for n in ("fig13_disturbance_step", "fig14_disturbance_sine") if n in first)
        + "; column `ŵ − w RMS`. "
        + _observer_text(rows),
        "",
        "## Metrics of every scenario",
        "",
        "Also as [metrics.csv](metrics.csv) and [metrics.json](metrics.json) (fields documented in its "
        "`fields` object). Numbers to 4 significant digits; — = not applicable (not a step, or diverged).",
        "",
        metrics_markdown(rows),
        "",
        "Metric definitions (`pm_mujoco/core/metrics.py`), over the window W = samples with t >= t_start_s:",
        "",
        _metric_definitions(),
        "",
        "## Figures",
        "",
        "Reference dashed black; plants C, C1, C2 in blue, orange, green; solid = NDOBC with observer, "
        "dash-dot = without observer, dotted = PID with the model feedforward, dash-dot-dot = plain PID; "
        "x = where a run hit the safety stop.",
        "",
        *fig_lines,
        "",
        "## Settings",
        "",
        "```json",
        json.dumps({k: v for k, v in s.items() if k != "plants"}, indent=2),
        "```",
        "",
    ]
    return "\n".join(lines)
