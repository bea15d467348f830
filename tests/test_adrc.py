"""The ``adrc`` controller: pyadrc's discrete ADRC through the project's one closed loop."""

from __future__ import annotations

import json

import numpy as np
import pyadrc
import pytest

from controllers import ADRC, ADRC_GAINS, make_controller
from pm_mujoco import PlantConfig, cli, muscle_set
from pm_mujoco.core.references import Sine, Step
from pm_mujoco.design.stability import sampled_data_stability
from pm_mujoco.design.tuning import corner_radii
from pm_mujoco.sim.batch import run_closed_loop_batch
from pm_mujoco.sim.rollout import run_closed_loop

SETS = ("C", "C1", "C2")


def _plant(name: str) -> PlantConfig:
    return PlantConfig(muscle=muscle_set(name))


def test_the_law_is_pyadrc_itself():
    """Replaying a closed-loop run through a plain pyadrc.StateSpace gives the same commands to the bit."""
    c = make_controller("adrc")
    traj = run_closed_loop(c, Sine(), _plant("C1"), duration_s=2.0)
    g = c.params
    # pyadrc as its user would drive it: ESO started at rest at x0 balancing p_init, fed y, u[k-1], r
    ref = pyadrc.StateSpace(2, g.dt_s, g.b0, g.w_cl, g.k_eso, eso_init=(traj.x_m[0], 0.0, -g.b0 * g.p_init_pa))
    ref.ukm1 = g.p_init_pa
    u_prev = g.p_init_pa
    expected = []
    for x, xr, p in zip(traj.x_m, traj.xr_m, traj.pressure_pa, strict=True):
        expected.append(ref(x, u_prev, xr))
        u_prev = p  # the plant applied p (pm-mujoco tells the ESO the applied pressure)
    raw = np.array(expected)
    assert np.array_equal(traj.pressure_cmd_pa, np.clip(raw, 0.0, 6.0e5))
    assert c.flags["saturated"] == int(np.sum((raw < 0.0) | (raw > 6.0e5)))


def test_position_only():
    """The velocity and the reference derivatives do not reach the law."""
    a, b = make_controller("adrc"), make_controller("adrc")
    for k in range(20):
        x, xr = 1e-3 * k, 0.015
        pa = a.compute(0.01 * k, x, 0.0, xr, 0.0, 0.0)
        pb = b.compute(0.01 * k, x, 0.3, xr, 0.2, -5.0)
        assert pa == pb
        a.notify_applied(pa)
        b.notify_applied(pb)


def test_lanes_equal_the_one_lane_run_bit_for_bit():
    plants = [_plant(s) for s in SETS]
    batch = run_closed_loop_batch(make_controller("adrc"), Step(), plants, duration_s=1.0)
    for i, plant in enumerate(plants):
        one = run_closed_loop(make_controller("adrc"), Step(), plant, duration_s=1.0)
        assert np.array_equal(batch.trajectory(i).pressure_pa, one.pressure_pa)
        assert np.array_equal(batch.trajectory(i).x_m, one.x_m)


@pytest.mark.parametrize("plant", SETS)
def test_stable_on_the_seed_scenarios(plant):
    """No safety stop on C/C1/C2; the step settles, the sine RMS is that of a 2nd-order lag."""
    step = run_closed_loop(make_controller("adrc"), Step(), _plant(plant))
    sine = run_closed_loop(make_controller("adrc"), Sine(), _plant(plant))
    assert not step.diverged and not sine.diverged
    assert abs(step.metrics().final_error_mm) < 0.01  # the ESO's integral action removes the offset
    # Position-only tracking with double closed-loop poles at -w_cl lags a 3 rad/s sine by about
    # 2*3/w_cl of its 15 mm amplitude, RMS (15/sqrt 2)*6/w_cl mm; allow the plant's model error on top.
    lag_rms_mm = 15.0 / np.sqrt(2.0) * 6.0 / ADRC_GAINS["w_cl"]
    assert 0.5 * lag_rms_mm < sine.metrics().rms_mm < 2.5 * lag_rms_mm


def test_sampled_data_stable_on_every_corner():
    """The shipped gains keep the spectral radius below 1 on all 64 corners at 2, 15, 30 mm."""
    radii = corner_radii(lambda: make_controller("adrc"))
    assert len(radii) == 64
    assert max(radii) < 0.95
    assert sampled_data_stability(make_controller("adrc")).spectral_radius < 0.95


def test_cli_rollout_json(capsys):
    assert cli.main(["rollout", "--controller", "adrc", "--reference", "sine", "--json", "--duration", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    direct = run_closed_loop(make_controller("adrc"), Sine(), _plant("C"), duration_s=3.0)
    assert out["diverged"] is False and out["controller"] == "adrc"
    assert out["rms_mm"] == direct.metrics().rms_mm
    assert out["gains"] == ADRC_GAINS


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"w_cl": 0.0}, "w_cl"), ({"k_eso": -1.0}, "k_eso"), ({"b0": float("nan")}, "b0"), ({"b0": 2.0}, "b0")],
)
def test_inputs_are_checked(kwargs, name):
    with pytest.raises(ValueError, match=f"Parameter `{name}`"):
        ADRC(**{**ADRC_GAINS, **kwargs})


def test_unknown_gain_is_named():
    with pytest.raises(ValueError, match=r"unknown ADRC gain\(s\) \['kp'\]"):
        make_controller("adrc", gains={"kp": 1.0})
    assert cli.main(["rollout", "--controller", "adrc", "--gain", "kp=1"]) == 2
