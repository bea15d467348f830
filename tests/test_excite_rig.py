"""``excite --rig``: an identification experiment logged on the rig profile, and its fit.

What the rig profile means for an open-loop log (docs/decisions.md, decision 25):

* the excitation is the valve command; the muscle sees the chamber pressure, a first-order lag
  of it (10 ms), and the log holds that chamber pressure (plus noise). Checked against
  scipy's zero-order-hold simulation of ``1/(tau*s + 1)`` driven by the command rebuilt from
  the excitation path, and against the chamber pressure MuJoCo integrated (read back from the
  recorded muscle force);
* the logged position is 10 ms late (RIG's one sample at 100 Hz), 10 samples at 1 kHz;
* ``identify --pressure linear --position-delay 0.01`` on a 30 s ``excite --rig`` log meets
  issue 12's limits on set C and two scaled muscles: F(P) and K(P) within 2 % at both ends of
  the pressure range, B(P) within 10 %, Coulomb within 20 %; without ``--position-delay`` the
  fit is far off (measured 14-39 % on F(P) and K(P));
* ``identify --position-delay auto`` (the delay estimated on the log's sample grid by the
  training part's output-error RMS) picks the true 10 ms on an ``excite --rig`` log, within one
  log sample, and its fit is the known-delay fit (bit-identical), meeting the same limits; on
  an ideal ``excite`` log (no delay) it picks 0;
* bad flags exit 2 with one line naming the flag.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.signal import StateSpace, lsim
from test_identify import COULOMB_N, VISCOUS_NS_PER_M, _assert_within_tolerance, _relative_errors, _scaled_muscles

from pm_mujoco.cli import main
from pm_mujoco.core.force_law import muscle_gain_bias
from pm_mujoco.core.muscle_files import save_muscle
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.rig_profile import RIG
from pm_mujoco.design.excite import RIG_POSITION_DELAY_S, excitation_path, excitation_pressures, run_excitation
from pm_mujoco.design.identify import advance_position, identify
from pm_mujoco.design.identify_report import write_identification
from pm_mujoco.design.logs import read_log

TAU_S = RIG.valve_time_constant_s


def _zoh_lag_reference(command_pa: np.ndarray, period_s: float, tau_s: float, p0_pa: float) -> np.ndarray:
    """The chamber pressure of ``tau*dPc/dt = u - Pc`` under a zero-order-held ``u`` (scipy's lsim)."""
    system = StateSpace([[-1.0 / tau_s]], [[1.0 / tau_s]], [[1.0]], [[0.0]])
    t = np.arange(command_pa.size) * period_s
    _, y, _ = lsim(system, command_pa, t, X0=[p0_pa], interp=False)
    return y


def test_rig_delay_in_time_is_one_100_hz_sample():
    assert RIG_POSITION_DELAY_S == pytest.approx(0.010, abs=1e-15)
    assert RIG.delay_samples == 1 and TAU_S == 0.010


def test_excite_rig_logs_the_lagged_chamber_pressure(tmp_path, capsys):
    out = tmp_path / "rig.csv"
    assert main(["excite", "--out", str(out), "--rig", "--duration", "3", "--pressure-noise", "0", "--seed", "2"]) == 0
    assert "chamber lag 10 ms, position 10 ms late" in capsys.readouterr().out
    log = read_log(out)
    # the command, rebuilt from the path (no run): the holding pressures of set C along it
    command = excitation_pressures(PlantConfig(), excitation_path(log.t_s, seed=2))
    reference = _zoh_lag_reference(command, 1e-3, TAU_S, command[0])
    assert np.max(np.abs(log.p_pa - reference)) < 1e-6  # Pa; measured 2.6e-10 Pa (the CSV keeps repr)
    assert np.max(np.abs(log.p_pa - command)) > 5.0e3  # the lag matters: it is not the command

    # the same run through the Python API: the log is the chamber pressure MuJoCo integrated
    ex = run_excitation(
        duration_s=3.0, seed=2, valve_time_constant_s=TAU_S, position_delay_s=0.01, pressure_noise_std_pa=0.0
    )
    assert np.array_equal(ex.log.p_pa, log.p_pa) and ex.config.valve_time_constant_s == TAU_S
    tr = ex.trajectory
    gain, bias = muscle_gain_bias(ex.config.muscle, tr.x_m, tr.xd_m_per_s)
    p_mujoco = (tr.muscle_force_n - bias) / gain  # the pressure the recorded force was made with
    assert np.max(np.abs(ex.p_true_pa - p_mujoco)) < 0.05  # Pa; measured 6.6e-3 Pa (RK4 on the lag)
    assert np.array_equal(ex.p_command_pa, tr.pressure_pa)
    # with noise: the logged pressure is the chamber pressure plus 0.5 kPa of noise
    noisy = run_excitation(duration_s=3.0, seed=2, valve_time_constant_s=TAU_S)
    assert 450.0 < np.std(noisy.log.p_pa - p_mujoco) < 550.0


def test_excite_delays_the_position_by_whole_log_samples():
    for rate, delay_samples in ((1000.0, 10), (500.0, 5)):
        ex = run_excitation(
            duration_s=2.0,
            rate_hz=rate,
            position_noise_std_m=0.0,
            encoder_resolution_m=0.0,
            position_delay_s=RIG_POSITION_DELAY_S,
        )
        d = delay_samples
        assert ex.position_delay_s == pytest.approx(0.01, abs=1e-15)
        assert np.array_equal(ex.log.x_m[d:], ex.x_true_m[:-d])  # the reading of 10 ms before
        assert np.all(ex.log.x_m[:d] == ex.x_true_m[0])  # before that: the first reading
    # identify's advance_position undoes it exactly on the uniform log
    back = advance_position(ex.log, ex.position_delay_s)
    assert back.t_s.size == ex.log.t_s.size - 5
    assert np.max(np.abs(back.x_m - ex.x_true_m[:-5])) < 1e-15


# -- identify on excite --rig logs --------------------------------------------------------------
@pytest.fixture(scope="module")
def rig_cases(tmp_path_factory):
    """30 s ``excite --rig`` logs (set C, seed 0; two scaled muscles, seeds 0 and 1), written by the CLI."""
    root = tmp_path_factory.mktemp("excite_rig")
    cases = []
    for i, (muscle, seed) in enumerate(zip([muscle_set("C"), *_scaled_muscles(2)], (0, 0, 1), strict=True)):
        true_file = save_muscle(root / f"true{i}.json", muscle, coulomb_n=COULOMB_N, viscous_ns_per_m=VISCOUS_NS_PER_M)
        log_file = root / f"log{i}.csv"
        argv = ["excite", "--out", str(log_file), "--rig", "--plant", str(true_file), "--seed", str(seed)]
        assert main(argv) == 0
        cases.append((muscle, log_file))
    return cases


def test_identify_excite_rig_logs_with_the_known_delay_meet_the_tolerances(rig_cases, tmp_path, capsys):
    capsys.readouterr()
    muscle, log_file = rig_cases[0]
    code = main(
        [
            *("identify", str(log_file), "--out", str(tmp_path / "fit")),
            *("--pressure", "linear", "--position-delay", "0.01", "--json"),
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    fitted = json.loads((tmp_path / "fit" / "muscle.json").read_text())
    assert fitted["K1"] == data["muscle"]["K1"] and data["position_delay_s"] == 0.01
    assert "Position delay taken out: 10 ms" in (tmp_path / "fit" / "report.md").read_text()
    assert data["validation_rms_mm"] < 0.2  # measured 0.072 mm
    for muscle, log_file in rig_cases:
        result = identify(read_log(log_file), pressure="linear", position_delay_s=0.01)
        _assert_within_tolerance(result, muscle)  # measured: F, K <= 0.27 %, B <= 5.3 %, Coulomb <= 2.7 %
        if log_file == rig_cases[0][1]:
            assert result.muscle.K1 == fitted["K1"]  # the CLI took the same delay


def test_identify_an_excite_rig_log_without_the_delay_is_far_off(rig_cases):
    muscle, log_file = rig_cases[0]
    errors = _relative_errors(identify(read_log(log_file), pressure="linear"), muscle)
    assert min(errors["F"] + errors["K"]) > 0.10  # measured 30-37 %: the delay must be given


# -- --position-delay auto -----------------------------------------------------------------------
def test_identify_auto_finds_the_rig_delay_and_fits_within_the_limits(rig_cases, tmp_path, capsys):
    capsys.readouterr()
    muscle, log_file = rig_cases[0]
    out = tmp_path / "auto"
    argv = ["identify", str(log_file), "--out", str(out), "--pressure", "linear", "--position-delay", "auto"]
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["position_delay_estimated"] is True
    assert abs(data["position_delay_s"] - 0.010) <= 0.001 + 1e-12  # one log sample; measured exactly 10 ms
    scan = data["position_delay_scan"]
    assert scan["delays_s"][scan["train_rms_mm"].index(min(scan["train_rms_mm"]))] == data["position_delay_s"]
    assert scan["step_s"] == 0.001 and scan["max_delay_s"] == 0.03 and not scan["at_bound"]
    assert len(scan["ee_delays_s"]) == 31 and len(scan["delays_s"]) <= 5  # affordable: measured 3 fits
    # the fit is the known-delay fit at the chosen delay, and meets the limits
    result = identify(read_log(log_file), pressure="linear", position_delay_s=data["position_delay_s"])
    assert data["muscle"]["K1"] == result.muscle.K1 and data["validation_rms_mm"] == result.validation_rms_mm
    _assert_within_tolerance(result, muscle)  # measured: F, K <= 0.27 %, B <= 5.3 %, Coulomb <= 2.7 %
    report = (out / "report.md").read_text()
    chosen_ms = f"{data['position_delay_s'] * 1e3:.4g}"
    assert f"**Chosen delay: {chosen_ms} ms**" in report
    assert any(row.startswith(f"| {chosen_ms} |") and "**chosen**" in row for row in report.splitlines())
    assert (out / "delay.png").stat().st_size > 10_000


def test_identify_auto_with_a_bound_below_the_delay_stops_at_the_bound_and_says_so(rig_cases, tmp_path):
    _, log_file = rig_cases[0]
    result = identify(read_log(log_file), pressure="linear", position_delay_s="auto", max_position_delay_s=0.004)
    scan = result.delay_scan
    assert result.position_delay_s == 0.004 and scan.at_bound  # the true 10 ms is outside [0, 4] ms
    assert scan.train_rms_mm[-1] < scan.train_rms_mm[-2]  # still falling at the bound
    write_identification(result, tmp_path)
    assert "the chosen delay is the search bound 4 ms" in (tmp_path / "report.md").read_text()


def test_identify_auto_picks_no_delay_on_an_ideal_excite_log(tmp_path):
    log_file = tmp_path / "ideal.csv"
    assert main(["excite", "--out", str(log_file), "--duration", "12", "--seed", "3"]) == 0
    result = identify(read_log(log_file), position_delay_s="auto", max_position_delay_s=0.01)
    assert result.position_delay_estimated and result.delay_scan.ee_choice_s <= 0.001
    assert result.position_delay_s <= 0.001  # one log sample; measured 0


# -- bad flags ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["excite", "--valve-lag", "0.5"], "--valve-lag: must be in [0, 0.2] s, got 0.5"),
        (["excite", "--valve-lag", "-0.01"], "--valve-lag: must be in [0, 0.2] s"),
        (["excite", "--valve-lag", "nan"], "--valve-lag"),
        (["excite", "--valve-lag", "0.0001"], "--valve-lag: with integrator RK4 must be 0 (no lag) or >="),
        (["excite", "--position-delay", "0.0015"], "--position-delay: must be a whole number of log periods"),
        (["excite", "--position-delay", "0.02"], "--position-delay: must be in [0, 0.01] s, got 0.02"),
        (["excite", "--rig", "--position-delay", "-1"], "--position-delay: must be in [0, 0.01] s"),
        (["excite", "--rig", "--rate", "125"], "--rig (its 10 ms position delay): must be a whole number of log"),
        (["identify", "LOG", "--position-delay", "-0.1"], "--position-delay: must be in [0, 1] s, got -0.1"),
        (["identify", "LOG", "--position-delay", "inf"], "--position-delay"),
        (["identify", "LOG", "--position-delay", "automatic"], "--position-delay: must be a delay in [0, 1] s or"),
        (["identify", "LOG", "--position-delay", "auto", "--max-position-delay", "0"], "--max-position-delay: must"),
        (["identify", "LOG", "--position-delay", "auto", "--max-position-delay", "2"], "--max-position-delay: must"),
        (["identify", "LOG", "--position-delay", "auto", "--max-position-delay", "nan"], "--max-position-delay"),
        (["identify", "LOG", "--position-delay", "0.01", "--max-position-delay", "0.02"], "--max-position-delay: only"),
        (["identify", "LOG", "--max-position-delay", "0.02"], "--max-position-delay: only with --position-delay auto"),
    ],
)
def test_rig_flags_are_validated(argv, expected, tmp_path, capsys):
    log = tmp_path / "log.csv"  # never read: the flag is refused first
    argv = [str(log) if a == "LOG" else a for a in argv]
    out = ["--out", str(tmp_path / ("o.csv" if argv[0] == "excite" else "o"))]
    code = main([*argv, *out, "--duration", "2"] if argv[0] == "excite" else [*argv, *out])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert expected in err, err
