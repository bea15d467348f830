"""The three-element fit (pm_mujoco.design.identify) on excitation logs of the realistic physics profile.

The excitation of :mod:`pm_mujoco.design.excite` (30 s, 1 kHz, seed 0, 5 um noise, 10 um
encoder, 500 Pa pressure noise, equilibrium start) is played on set C with the seed's physics,
the chamber alone, the realistic profile (chamber + 12 N hysteresis) and a 24 N hysteresis. On
the realistic profile the command is the regulator's set point; the log holds what a pressure
transducer at the muscle reads: the chamber pressure over each 1 ms sample (the engine tells the
controller the hold's mean chamber pressure; with one physics step per sample that is the
pressure that acted over it, so ``identify(pressure="hold")`` models the log's pressure
exactly). The script prints the fit and its train and held-out output-error residuals, against
set C's true coefficients. Usage: ``python scripts/identify_realistic.py``.
"""

from __future__ import annotations

import sys

import numpy as np

from controllers.playback import PlaybackPressure
from pm_mujoco.core.hysteresis import HysteresisParams
from pm_mujoco.core.params import PlantConfig
from pm_mujoco.core.physics import RealisticPhysics
from pm_mujoco.core.references import Step
from pm_mujoco.core.rig_profile import Rig
from pm_mujoco.design.excite import DEFAULT_BAND_M, excitation_path, excitation_pressures
from pm_mujoco.design.identify import identify
from pm_mujoco.design.logs import RigLog
from pm_mujoco.sim.rollout import run_closed_loop

RATE_HZ = 1000.0
DURATION_S = 30.0
SEED = 0
PRESSURE_NOISE_PA = 500.0


class _Listening(PlaybackPressure):
    """The excitation, keeping every pressure the loop tells it."""

    def reset(self) -> None:
        super().reset()
        self.told = []

    def notify_applied(self, pressure_pa: float) -> None:
        super().notify_applied(pressure_pa)
        self.told.append(float(pressure_pa))


def excitation_log(physics) -> RigLog:
    """The log of the excitation on set C with the physics profile ``physics``."""
    config = PlantConfig()
    period = 1.0 / RATE_HZ
    rig = Rig(
        position_only=True,
        position_noise_std_m=5e-6,
        encoder_resolution_m=1e-5,
        sensor_seed=SEED,
        equilibrium_start=True,
    )
    t = np.arange(round(DURATION_S / period) + 1) * period
    path = excitation_path(t, DEFAULT_BAND_M, SEED)
    controller = _Listening(excitation_pressures(config, path), dt_s=period, pressure_limits_pa=(0.0, 6e5))
    traj = run_closed_loop(
        controller,
        Step(amplitude_m=0.0, initial_m=float(path[0])),
        config,
        control_rate_hz=RATE_HZ,
        duration_s=DURATION_S,
        x0_m=float(path[0]),
        on_divergence="return",
        controller_model=config.muscle,
        rig=rig,
        physics=physics,
    )
    if traj.diverged:
        raise RuntimeError(traj.divergence)
    if physics == "seed":
        p = traj.pressure_pa.copy()
    else:  # told at each sample: the set point, then (after the hold) the chamber pressure that acted
        held = np.array(controller.told[1::2])
        p = np.append(held, held[-1])
    rng = np.random.default_rng([SEED, 1])
    return RigLog(traj.t_s.copy(), traj.x_measured_m.copy(), p + PRESSURE_NOISE_PA * rng.standard_normal(p.size))


def main() -> int:
    truth = PlantConfig().muscle.coefficients()
    print(
        "set C (B0 fitted includes the 5 N*s/m viscous friction): " + " ".join(f"{k}={v:.4g}" for k, v in truth.items())
    )
    cases = {
        "seed": "seed",
        "chamber only": RealisticPhysics(hysteresis=None),
        "realistic (chamber + 12 N hysteresis)": "realistic",
        "chamber + 24 N hysteresis": RealisticPhysics(hysteresis=HysteresisParams(width_n=24.0)),
    }
    for name, physics in cases.items():
        r = identify(excitation_log(physics), pressure="hold")
        coefficients = " ".join(f"{k}={v:.4g}" for k, v in r.muscle.coefficients().items())
        print(
            f"{name:40s} train {r.train_rms_mm:.4f} mm, held-out {r.validation_rms_mm:.4f} mm, "
            f"Coulomb {r.coulomb_n:.2f} N, {coefficients}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
