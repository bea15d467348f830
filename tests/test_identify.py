"""Identification: fit eq. 1-5 and Coulomb friction to rig logs (``pm-mujoco identify``).

Acceptance of issue 12, measured against the true coefficients of the simulated muscle:

* logs made by ``excite`` (the MuJoCo rig) on muscles whose six coefficients are scaled
  independently by 0.75-1.25 from set C, with 2 N Coulomb and 5 N*s/m viscous friction, 5 um
  position noise, a 10 um encoder and 0.5 kPa pressure noise, 30 s at 1 kHz: F(P) and K(P)
  within 2 % at both ends of the logged pressure range, B(P) within 10 %, Coulomb within 20 %.
  The viscous friction cannot be told apart from B0, so the fitted B(P) is compared with
  the muscle's B(P) + 5 N*s/m;
* the same on a log made by integrating eq. 1-5 with scipy (DOP853 with exact stick-slip
  events, no MuJoCo), sampled non-uniformly, with a continuously varying pressure;
* closing the loop: NDOBC with the identified model on the true muscle
  (``rollout --plant true.json --model fitted.json``) tracks the sine with no safety stop;
* each bad log gets its own test (one line on stderr, exit 2, naming the problem).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pm_mujoco.cli import main
from pm_mujoco.core.muscle_files import save_muscle
from pm_mujoco.core.params import COEFFICIENT_NAMES, PlantConfig, muscle_set
from pm_mujoco.design.excite import ExcitationPath, run_excitation
from pm_mujoco.design.identify import curves_at, identify, simulate_log
from pm_mujoco.design.identify_report import write_identification
from pm_mujoco.design.logs import RigLog, read_log
from pm_mujoco.sim.plant import Plant

COULOMB_N, VISCOUS_NS_PER_M = 2.0, 5.0
#: The acceptance tolerances (relative).
TOLERANCE = {"F": 0.02, "K": 0.02, "B": 0.10}
COULOMB_TOLERANCE = 0.20


def _scaled_muscles(n: int):
    """``n`` muscles with each coefficient scaled by a seeded uniform draw in [0.75, 1.25]."""
    rng = np.random.default_rng(12)
    return [
        muscle_set("C").scaled(**dict(zip(COEFFICIENT_NAMES, rng.uniform(0.75, 1.25, 6), strict=True)))
        for _ in range(n)
    ]


def _truth(muscle) -> dict:
    """What the log can identify: the coefficients, B0 with the viscous friction, the Coulomb level."""
    true = dict(muscle.coefficients())
    true["B0"] += VISCOUS_NS_PER_M
    true["coulomb_n"] = COULOMB_N
    return true


def _relative_errors(result, muscle) -> dict:
    true = curves_at(_truth(muscle), result.pressure_range_pa)
    fitted = result.curves()
    errors = {name: [abs(f / t - 1.0) for f, t in zip(fitted[name], true[name], strict=True)] for name in "FKB"}
    errors["coulomb"] = abs(result.coulomb_n / COULOMB_N - 1.0)
    return errors


def _assert_within_tolerance(result, muscle) -> None:
    errors = _relative_errors(result, muscle)
    for name, tol in TOLERANCE.items():
        assert max(errors[name]) <= tol, (name, errors[name], result.pressure_range_pa)
    assert errors["coulomb"] <= COULOMB_TOLERANCE, errors["coulomb"]


# -- logs made by excite on the MuJoCo rig ----------------------------------------------------------
@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """Two scaled muscles: their excite logs (30 s at 1 kHz, full noise) and the fits by the CLI."""
    root = tmp_path_factory.mktemp("identify")
    cases = []
    for i, muscle in enumerate(_scaled_muscles(2)):
        true_file = save_muscle(root / f"true{i}.json", muscle, coulomb_n=COULOMB_N, viscous_ns_per_m=VISCOUS_NS_PER_M)
        log_file = root / f"log{i}.csv"
        assert main(["excite", "--out", str(log_file), "--plant", str(true_file), "--seed", str(i)]) == 0
        out = root / f"fit{i}"
        out.mkdir()
        result = identify(read_log(log_file))
        write_identification(result, out, source=str(log_file))
        cases.append((muscle, true_file, log_file, out, result))
    return cases


def test_identify_excite_logs_of_scaled_muscles_meet_the_tolerances(identified):
    for muscle, _, _, out, result in identified:
        _assert_within_tolerance(result, muscle)
        written = json.loads((out / "muscle.json").read_text())
        assert written["F1"] == result.muscle.F1 and written["coulomb_n"] == result.coulomb_n
        assert written["viscous_ns_per_m"] == 0.0  # folded into B0
        # the 95 % half-widths over the magnitudes, from which `tune --model` takes its box
        coefficients = result.muscle.coefficients()
        expected = {n: 1.96 * result.std[n] / abs(coefficients[n]) for n in COEFFICIENT_NAMES}
        assert written["ci95_relative"] == pytest.approx(expected, rel=1e-12)
        print("ci95_relative [%]:", {n: round(100 * v, 3) for n, v in written["ci95_relative"].items()})
        assert result.validation_rms_mm < 0.2  # noise-driven: about 0.07 mm measured
        report = (out / "report.md").read_text()
        assert "RMS of simulated minus logged position" in report and "1-sigma" in report
        assert (out / "fit.png").stat().st_size > 10_000


def test_identify_json_output(identified, capsys, tmp_path):
    _, _, log_file, _, result = identified[0]
    assert main(["identify", str(log_file), "--out", str(tmp_path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["muscle"]) >= set(COEFFICIENT_NAMES) | {"coulomb_n", "mass_kg"}
    assert data["validation_rms_mm"] == result.validation_rms_mm  # deterministic: the same fit
    assert data["muscle"]["K1"] == result.muscle.K1
    assert json.loads((tmp_path / "muscle.json").read_text())["F0"] == result.muscle.F0


def test_closing_the_loop_ndobc_with_the_identified_model_tracks_the_sine(identified, capsys):
    for _, true_file, _, out, _ in identified:
        argv = ["rollout", "--controller", "ndobc", "--reference", "sine", "--plant", str(true_file), "--json"]
        code = main([*argv, "--model", str(out / "muscle.json")])
        res = json.loads(capsys.readouterr().out)
        assert code == 0 and not res["diverged"], res["divergence"]
        assert res["rms_mm"] < 0.05, res["rms_mm"]  # measured: see the report


# -- a log made by scipy (no MuJoCo) ----------------------------------------------------------------
def _scipy_log(muscle, duration_s: float, seed: int) -> RigLog:
    """Eq. 1-5 with ideal Coulomb friction (stick-slip by events), integrated by DOP853.

    The pressure is the continuous holding pressure of the excitation path; the samples are
    at 1 kHz with +-0.3 ms jitter (non-uniform), then noise and quantisation as on the rig.
    """
    m, fc, c = muscle, COULOMB_N, VISCOUS_NS_PER_M
    rate = 1000.0
    n = round(duration_s * rate) + 1
    path = ExcitationPath(np.arange(n) / rate, seed=seed)

    def pressure(t):
        x = path(t)
        return (m.weight_n - m.F0 + m.K0 * x) / (m.F1 - m.K1 * x)

    def q(t, x, v):  # every force but Coulomb friction [N]
        p = pressure(t)[0]
        return m.F0 + m.F1 * p - (m.K0 + m.K1 * p) * x - (m.B0 + m.B1 * p + c) * v - m.weight_n

    rng = np.random.default_rng(seed)
    t_s = np.arange(n) / rate + rng.uniform(-0.3e-3, 0.3e-3, n)
    t_s[0] = 0.0
    x_true = np.empty(n)
    t, y, mode, k = 0.0, np.array([path(0.0)[0], 0.0]), 0, 0  # mode 0 stuck, +-1 sliding up/down
    stalled = False
    while k < n:
        if mode == 0:

            def fun(tt, yy):
                return [0.0, 0.0]

            def event(tt, yy):
                return abs(q(tt, yy[0], 0.0)) - fc

            event.direction = 1
        else:

            def fun(tt, yy, s=mode):
                return [yy[1], (q(tt, yy[0], yy[1]) - s * fc) / m.mass_kg]

            def event(tt, yy):
                return yy[1]

            event.direction = -mode
        event.terminal = True
        # After an event that made no progress (a grazing contact: v = 0 and |q| = Fc at once)
        # take 1 us in the new mode without events, so the integration cannot stall.
        end = min(t + 1e-6, t_s[-1]) if stalled else t_s[-1]
        sol = solve_ivp(
            fun,
            (t, end),
            y,
            "DOP853",
            t_eval=t_s[k:][t_s[k:] <= end],
            events=None if stalled else event,
            rtol=1e-10,
            atol=1e-13,
            max_step=5e-3,
        )
        got = np.asarray(sol.t).size
        if got:
            x_true[k : k + got] = np.asarray(sol.y)[0]
        k += got
        if stalled or sol.status != 1:
            if end >= t_s[-1]:
                break
            t, y, stalled = end, np.asarray(sol.y)[:, -1].copy() if got else y, False
            if mode != 0 and abs(q(t, y[0], 0.0)) <= fc and abs(y[1]) < 1e-9:
                y[1], mode = 0.0, 0
            continue
        t_event = float(sol.t_events[0][0])
        stalled = t_event - t < 1e-9
        t, y = t_event, sol.y_events[0][0].copy()
        if mode != 0:
            y[1] = 0.0
        force = q(t, y[0], 0.0)
        mode = 0 if mode != 0 and abs(force) <= fc else (1 if force > 0 else -1)
    assert k == n
    x_log = np.round((x_true + 5e-6 * rng.standard_normal(n)) / 1e-5) * 1e-5
    p_log = pressure(t_s) + 500.0 * rng.standard_normal(n)
    return RigLog(t_s, x_log, p_log)


def test_identify_a_scipy_log_non_uniform_with_continuous_pressure():
    muscle = _scaled_muscles(3)[2]
    log = _scipy_log(muscle, 15.0, seed=5)  # 15 s to keep the test short; 30 s measured by hand
    assert np.ptp(np.diff(log.t_s)) > 0.5e-3  # really non-uniform
    result = identify(log, pressure="linear")
    _assert_within_tolerance(result, muscle)


# -- the excitation itself ---------------------------------------------------------------------------
def test_excite_is_seeded_and_refuses_a_muscle_it_cannot_hold(tmp_path):
    a = run_excitation(duration_s=2.0, seed=3)
    b = run_excitation(duration_s=2.0, seed=3)
    c = run_excitation(duration_s=2.0, seed=4)
    assert np.array_equal(a.log.x_m, b.log.x_m) and np.array_equal(a.log.p_pa, b.log.p_pa)
    assert not np.array_equal(a.log.p_pa, c.log.p_pa)
    # the log is the truth seen through the sensor: quantised to 10 um, noise of about 5 um
    assert np.allclose(a.log.x_m / 1e-5, np.round(a.log.x_m / 1e-5), atol=1e-6)
    assert 3e-6 < np.std(a.log.x_m - a.x_true_m) < 8e-6
    assert 400.0 < np.std(a.log.p_pa - a.p_true_pa) < 600.0
    soft = PlantConfig(muscle=muscle_set("C").scaled(F1=0.75, K0=0.75, K1=1.25))  # K(P) < 0 in the band
    with pytest.raises(ValueError, match="stiffness K"):
        run_excitation(soft, duration_s=2.0)


# -- bad logs: one test each ---------------------------------------------------------------------------
def _write_csv(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n")
    return path


def _good_rows(n=3000, rate=1000.0):
    ex = run_excitation(duration_s=(n - 1) / rate, rate_hz=rate, seed=0)
    return np.column_stack([ex.log.t_s, ex.log.x_m, ex.log.p_pa])


@pytest.fixture(scope="module")
def good_rows():
    return _good_rows()


def _identify_fails(tmp_path, capsys, log_path, *extra) -> str:
    code = main(["identify", str(log_path), "--out", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_bad_log_too_short(tmp_path, capsys, good_rows):
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,p_pa", good_rows[:150]))
    assert "too short" in err and "150 samples" in err
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "b.csv", "t_s,x_m,p_pa", good_rows[:1500]))
    assert "too short" in err  # 1.5 s of samples


def test_bad_log_non_monotonic_time(tmp_path, capsys, good_rows):
    rows = good_rows.copy()
    rows[1000, 0] = rows[998, 0]
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,p_pa", rows))
    assert "must increase strictly" in err and "sample 1000" in err


def test_bad_log_nan(tmp_path, capsys, good_rows):
    rows = good_rows.copy()
    rows[500, 2] = np.nan
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,p_pa", rows))
    assert "row 502" in err and "'p_pa'" in err and "nan" in err


def test_bad_log_missing_column(tmp_path, capsys, good_rows):
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,pressure", good_rows))
    assert "missing column 'p_pa'" in err and "--columns" in err
    # the same file read through --columns is fine up to the fit
    path = _write_csv(tmp_path / "b.csv", "time,x_m,pressure", good_rows)
    assert main(["identify", str(path), "--out", str(tmp_path / "ok"), "--columns", "t=time,p=pressure"]) == 0
    capsys.readouterr()


def test_bad_log_rate_below_100_hz(tmp_path, capsys, good_rows):
    rows = good_rows[::20]  # 50 Hz
    rows = np.vstack([rows] * 2)
    rows[:, 0] = np.arange(rows.shape[0]) * 0.02
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,p_pa", rows))
    assert "rate 50 Hz is below 100 Hz" in err


def test_bad_log_constant_pressure(tmp_path, capsys, good_rows):
    rows = good_rows.copy()
    rows[:, 2] = 2.1e5 + 500.0 * np.random.default_rng(0).standard_normal(rows.shape[0])
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,p_pa", rows))
    assert "too little excitation" in err and "F1, K1 and B1 are not identifiable" in err


def test_bad_log_no_motion(tmp_path, capsys, good_rows):
    rows = good_rows.copy()
    rows[:, 1] = 0.02 + np.round(rows[:, 0] * 1e-3 / 1e-5) * 1e-5  # a slow creep of 1 mm/s, one way
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,p_pa", rows))
    assert "too little excitation" in err and "B0, B1 and coulomb_n are not identifiable" in err


def test_bad_log_collinear_regressor(tmp_path, capsys, good_rows):
    rows = good_rows.copy()
    # the pressure made an exact affine function of the position: P and x carry one signal
    rows[:, 2] = 2.0e5 + 2.0e6 * (rows[:, 1] - 0.02)
    err = _identify_fails(tmp_path, capsys, _write_csv(tmp_path / "a.csv", "t_s,x_m,p_pa", rows))
    assert "ill-conditioned" in err and "not identifiable:" in err


def test_bad_log_unreadable_file(tmp_path, capsys):
    err = _identify_fails(tmp_path, capsys, tmp_path / "nope.csv")
    assert "cannot read it" in err


#: How far identify's simulator may drift from the MuJoCo plant over 2 s [m]. Both integrate
#: the same friction-free eq. 1-5 with the classic RK4 tableau at the same 1 ms step, so they
#: differ only by rounding (the plant evaluates the force as ``gain*P + bias``, the simulator
#: as ``F(P) - K(P)*x - B(P)*xd``): measured 2.0e-16 m. RK4's own truncation error does not
#: enter; a different model, step or pressure timing would show at the 1e-6 m level and above.
TIE_TOLERANCE_M = 1e-12


def test_simulator_is_the_mujoco_plant_on_the_same_pressure():
    """identify's RK4 model (no friction) and the MuJoCo plant follow one pressure signal alike."""
    muscle = muscle_set("C")
    config = PlantConfig(muscle=muscle, coulomb_friction_n=0.0, viscous_friction_ns_per_m=0.0)
    h = config.timestep_s
    n = round(2.0 / h)
    t = h * np.arange(n + 1)
    p = (
        muscle.holding_pressure_pa(0.015)
        + 1.5e4 * np.sin(2 * np.pi * 1.3 * t)
        + 0.5e4 * np.sign(np.sin(2 * np.pi * 3.1 * t))
    )
    plant = Plant(config)
    plant.reset(x0_m=0.015, pressure0_pa=p[0])
    x = np.empty(n + 1)
    x[0] = plant.x_m
    for k in range(n):
        plant.set_pressure(p[k])  # held over [t_k, t_k + h), as the simulator's "hold"
        plant.step(1)
        x[k + 1] = plant.x_m
    assert x.max() - x.min() > 0.02  # the mass travels (20+ mm), clear of the end stops
    params = {**muscle.coefficients(), "coulomb_n": 0.0}
    sim = simulate_log(params, RigLog(t, x, p), mass_kg=muscle.mass_kg, x0_m=0.015, v0_m_per_s=0.0)
    assert np.max(np.abs(sim - x)) <= TIE_TOLERANCE_M
