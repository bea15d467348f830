"""The files of ``pm-mujoco identify``: the muscle file, the report and the figure.

``DIR/muscle.json`` is a muscle file (:mod:`pm_mujoco.core.muscle_files`) of the fitted
coefficients, the mass used, the fitted Coulomb level, ``viscous_ns_per_m = 0`` (the rig's
viscous friction is inside ``B0``) and ``ci95_relative``, each coefficient's 95 % confidence
half-width over its magnitude (:meth:`~pm_mujoco.design.identify.IdentifyResult.ci95_relative`;
left out if one is not finite), from which ``pm-mujoco tune`` takes its uncertainty box.
``DIR/report.md`` lists the coefficients with their
uncertainty, the curves at both ends of the pressure range and the held-out validation;
``DIR/fit.png`` is :func:`pm_mujoco.views.identify_figures.plot_identification`. With an estimated position
delay (``--position-delay auto``) the report has the scan, the JSON ``position_delay_estimated``
and ``position_delay_scan``, and ``DIR/delay.png`` is :func:`pm_mujoco.views.identify_figures.plot_delay_scan`.
"""

from __future__ import annotations

import math
from pathlib import Path

from pm_mujoco.core.muscle_files import muscle_to_dict, save_muscle
from pm_mujoco.design.identify import PARAMETER_NAMES, PARAMETER_UNITS, IdentifyResult

__all__ = ["result_summary", "write_identification"]


def _ci(result: IdentifyResult) -> dict | None:
    """The muscle file's ``ci95_relative`` (``None`` if one is not finite)."""
    ci = result.ci95_relative()
    return ci if all(math.isfinite(v) for v in ci.values()) else None


def result_summary(result: IdentifyResult) -> dict:
    """The JSON of ``identify --json``: ``{"muscle": {...}, "validation_rms_mm": ...}`` and more."""
    return {
        "muscle": muscle_to_dict(
            result.muscle, coulomb_n=result.coulomb_n, viscous_ns_per_m=0.0, ci95_relative=_ci(result)
        ),
        "validation_rms_mm": result.validation_rms_mm,
        "train_rms_mm": result.train_rms_mm,
        "std": result.std,
        "pressure_range_pa": list(result.pressure_range_pa),
        "curves": {k: list(v) for k, v in result.curves().items()},
        "curve_std": {k: list(v) for k, v in result.curve_std.items()},
        "split_time_s": result.split_time_s,
        "position_delay_s": result.position_delay_s,
        "position_delay_estimated": result.position_delay_estimated,
        **({"position_delay_scan": result.delay_scan.to_dict()} if result.delay_scan is not None else {}),
        "runtime_s": result.runtime_s,
    }


def _delay_text(delay_s: float, estimated: bool = False) -> str:
    if estimated:
        return (
            f"Position delay estimated (`--position-delay auto`, see below): {delay_s * 1e3:.4g} ms taken out "
            f"(the position logged at t + {delay_s * 1e3:.4g} ms is used at t; the samples counted here are those "
            "left). "
        )
    if delay_s == 0.0:
        return "No position delay taken out. "
    return (
        f"Position delay taken out: {delay_s * 1e3:.4g} ms (the position logged at t + {delay_s * 1e3:.4g} ms is "
        "used at t; the samples counted here are those left). "
    )


_ALL_ROWS = 31  # a scan of at most this many delays is listed in full


def _rms_text(value: float) -> str:
    return f"{value:.4g}" if math.isfinite(value) else "fit failed"


def _scan_lines(result: IdentifyResult) -> list[str]:
    scan = result.delay_scan
    if scan is None:
        return []
    ms = 1e3
    lines = [
        "## Position delay (estimated)",
        "",
        f"**Chosen delay: {scan.chosen_s * ms:.4g} ms**, searched on the log's sample grid (step "
        f"{scan.step_s * ms:.4g} ms, the median sample period) in [0, {scan.max_delay_s * ms:.4g}] ms; "
        f"search time {scan.runtime_s:.3g} s.",
        "",
        f"1. Equation-error pre-scan over every delay of the grid (residual RMS of step 1 on the training part): "
        f"lowest at {scan.ee_choice_s * ms:.4g} ms.",
        "2. Output-error fits from there, moving to the better neighbour until a delay beats both of its "
        "neighbours (its one neighbour at a bound). The criterion is the **training** part's residual RMS; "
        "the held-out part is not used for the choice (its RMS is shown for information), so the validation "
        "above stays honest.",
        "",
    ]
    if scan.at_bound:
        lines += [
            f"**Warning:** the chosen delay is the search bound {scan.max_delay_s * ms:.4g} ms; the true delay may "
            "be larger: run again with a larger `--max-position-delay`.",
            "",
        ]
    fitted = dict(zip(scan.delays_s, zip(scan.train_rms_mm, scan.validation_rms_mm, strict=True), strict=True))
    i_ee = scan.ee_delays_s.index(scan.ee_choice_s)
    show = len(scan.ee_delays_s) <= _ALL_ROWS
    lines += [
        "| delay [ms] | equation-error RMS [N] (pre-scan) | training RMS [mm] (criterion) | "
        "held-out RMS [mm] (not used) | |",
        "|---|---|---|---|---|",
    ]
    for i, (d, ee) in enumerate(zip(scan.ee_delays_s, scan.ee_rms_n, strict=True)):
        if not (show or d in fitted or abs(i - i_ee) <= 3):
            continue
        tr, va = (_rms_text(v) for v in fitted[d]) if d in fitted else ("", "")
        mark = "**chosen**" if d == scan.chosen_s else ("pre-scan minimum" if i == i_ee else "")
        lines.append(f"| {d * ms:.4g} | {ee:.4g} | {tr} | {va} | {mark} |")
    if not show:
        lines += ["", "(Rows shown: the fitted delays and 3 either side of the pre-scan's minimum; the JSON has all.)"]
    lines.append("")
    return lines


def _report(result: IdentifyResult, source: str, files: dict[str, str]) -> str:
    p_lo, p_hi = result.pressure_range_pa
    delay_text = _delay_text(result.position_delay_s, result.position_delay_estimated)
    params = result.parameters()
    lines = [
        "# Identified muscle",
        "",
        f"Log: `{source}`, {result.log_t_s.size} samples over {result.log_t_s[-1] - result.log_t_s[0]:.4g} s "
        f"(mean rate {result.rate_hz:.5g} Hz). Mass {result.muscle.mass_kg:g} kg (given, not fitted). "
        f"Pressure between samples: `{result.pressure_mode}`. {delay_text}"
        f"Fit on t < {result.split_time_s:.4g} s "
        f"({result.windows} windows, RK4 step {result.step_s * 1e3:.4g} ms, {result.iterations} evaluations, "
        f"{result.runtime_s:.3g} s); the rest is held out.",
        "",
        "## Coefficients",
        "",
        "| parameter | value | 1-sigma | 95 % half-width [% of value] | unit | equation-error start |",
        "|---|---|---|---|---|---|",
    ]
    ci = result.ci95_relative()
    for name in PARAMETER_NAMES:
        rel = f"{ci[name] * 100:.2g}" if name in ci else ""
        lines.append(
            f"| `{name}` | {params[name]:.6g} | {result.std[name]:.2g} | {rel} | {PARAMETER_UNITS[name]} | "
            f"{result.equation_error[name]:.6g} |"
        )
    lines += [
        "",
        "`B0` includes the rig's viscous friction: a viscous force `c*xd` cannot be told apart from "
        "`B0*xd`, so `muscle.json` has `viscous_ns_per_m` = 0. (On the simulated rig, with its default "
        "5 N*s/m, the fitted `B0` is the muscle's `B0` + 5 N*s/m.)",
        "",
        "## The curves at both ends of the logged pressure range",
        "",
        f"Pressure range: {p_lo / 1e3:.4g} kPa to {p_hi / 1e3:.4g} kPa (1st and 99th percentile of the log). "
        "Outside it the fit is an extrapolation.",
        "",
        f"| curve | at {p_lo / 1e3:.4g} kPa | at {p_hi / 1e3:.4g} kPa | unit |",
        "|---|---|---|---|",
    ]
    curves = result.curves()
    for name, unit in (("F", "N"), ("K", "N/m"), ("B", "N*s/m")):
        lo, hi = curves[name]
        s_lo, s_hi = result.curve_std[name]
        lines.append(f"| `{name}(P)` | {lo:.5g} +- {s_lo:.2g} | {hi:.5g} +- {s_hi:.2g} | {unit} |")
    lines += [
        "",
        "## Validation on the held-out part",
        "",
        f"The fitted model, driven by the logged pressure from the smoothed state at t = {result.split_time_s:.4g} s, "
        f"simulated in one piece to the end of the log: **RMS of simulated minus logged position "
        f"{result.validation_rms_mm:.4g} mm** ({result.validation_t_s.size} samples). On the training windows "
        f"the RMS is {result.train_rms_mm:.4g} mm. Both include the position sensor's noise and quantisation and "
        "the motion that the pressure sensor's noise drives in the simulation.",
        "",
        *_scan_lines(result),
        "## Method",
        "",
        "1. Equation error: least squares of `M*(xdd + g)` on `[1, P, -x, -P*x, -xd, -P*xd, -sgn(xd)]` over the "
        "samples where the mass moves, with derivatives from a Savitzky-Golay filter (cubic, about 21 ms). "
        "Biased by noise and quantisation; used as the start.",
        "2. Output error: the training part in 1 s windows, each simulated (RK4, eq. 1-5 with Coulomb "
        "friction that sticks) from the smoothed state at its start and driven by the logged pressure; "
        "`scipy.optimize.least_squares` (Levenberg-Marquardt) on the position error.",
        "3. Uncertainty: `s^2 (J^T J)^-1` at the solution, `J` the Jacobian of the output-error residual and "
        "`s^2` its mean square per degree of freedom. It assumes white residuals; they are not (quantisation, "
        "pressure noise filtered by the plant), so read it as a lower bound.",
        "",
        "## Use it",
        "",
        "```bash",
        f"pm-mujoco rollout --model {files['muscle']}            # the controller's model",
        f"pm-mujoco rollout --plant {files['muscle']}            # simulate this muscle",
        "```",
        "",
    ]
    return "\n".join(lines)


def write_identification(result: IdentifyResult, out: str | Path, source: str = "log") -> dict[str, str]:
    """Write ``muscle.json``, ``report.md``, ``fit.png`` (and ``delay.png``) into ``out``; returns their paths."""
    from pm_mujoco.views.identify_figures import plot_delay_scan, plot_identification  # matplotlib only when writing

    out = Path(out)
    files = {"muscle": str(out / "muscle.json"), "report": str(out / "report.md"), "figure": str(out / "fit.png")}
    if result.delay_scan is not None:
        files["delay_figure"] = str(out / "delay.png")
    save_muscle(
        files["muscle"],
        result.muscle,
        coulomb_n=result.coulomb_n,
        viscous_ns_per_m=0.0,
        name=f"identified from {Path(source).name}",
        ci95_relative=_ci(result),
    )
    Path(files["report"]).write_text(_report(result, source, files))
    plot_identification(result, files["figure"])
    if result.delay_scan is not None:
        plot_delay_scan(result.delay_scan, files["delay_figure"])
    return files
