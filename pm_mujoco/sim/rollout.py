"""The closed loop of one plant: a digital controller at a fixed rate over MuJoCo physics.

:func:`run_closed_loop` is the one-lane view of the closed-loop engine
(:mod:`pm_mujoco.sim.engine`, which describes the loop and its safety stop), on either force
path, optionally through a :class:`~pm_mujoco.core.sensing.Sensor`. :class:`Trajectory` holds
one run.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controllers import Controller
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.metrics import (
    TRANSIENT_WINDOW_S,
    TrackingMetrics,
    TransientMetrics,
    step_spec,
    tracking_metrics,
    transient_metrics,
)
from pm_mujoco.core.params import MuscleParams, PlantConfig, check_range
from pm_mujoco.core.physics import RealisticPhysics, physics_profile
from pm_mujoco.core.references import Reference
from pm_mujoco.core.rig_profile import IDEAL, Rig, check_rig
from pm_mujoco.core.sensing import Sensor
from pm_mujoco.sim.engine import END_STOP_MARGIN_M, PlantLane, control_substeps, run_engine, run_meta
from pm_mujoco.sim.plant import Plant

__all__ = ["END_STOP_MARGIN_M", "Trajectory", "control_substeps", "run_closed_loop"]

_FIELDS = (
    ("t_s", "time [s]"),
    ("x_m", "contraction x [m]"),
    ("xd_m_per_s", "velocity [m/s]"),
    ("xr_m", "reference [m]"),
    ("xrd_m_per_s", "reference velocity [m/s]"),
    ("xrdd_m_per_s2", "reference acceleration [m/s^2]"),
    ("pressure_cmd_pa", "commanded pressure [Pa]"),
    ("pressure_pa", "applied pressure [Pa]"),
    ("muscle_force_n", "muscle force [N]"),
    ("disturbance_estimate_n", "observer estimate w_hat [N] (nan if none)"),
    ("disturbance_true_n", "true lumped disturbance w [N] (nan unless recorded)"),
)


@dataclass
class Trajectory:
    """One closed-loop run, sampled at the control instants.

    Attributes
    ----------
    t_s, x_m, xd_m_per_s, xr_m, xrd_m_per_s, xrdd_m_per_s2 : ndarray
        Time [s], state [m, m/s] and reference [m, m/s, m/s^2] at each control instant.
    pressure_cmd_pa, pressure_pa : ndarray
        Commanded and applied (clamped) pressure held from that instant [Pa].
    muscle_force_n : ndarray
        Muscle force at the instant, with the new pressure [N].
    disturbance_estimate_n : ndarray
        The controller's disturbance estimate [N] (NaN for controllers without one).
    disturbance_true_n : ndarray
        The lumped disturbance the controller's model does not explain [N] (NaN unless the
        run was made with ``record_true_disturbance=True``).
    x_measured_m, xd_measured_m_per_s : ndarray or None
        What the controller was given as position [m] and velocity [m/s] when the run used a
        ``sensor`` (``None`` otherwise: the controller saw ``x_m``, ``xd_m_per_s``).
    chamber_pressure_pa : ndarray or None
        On a physics profile with a chamber (:mod:`pm_mujoco.core.physics`), the chamber's gauge
        pressure at each instant [Pa] (``pressure_pa`` is then the regulator's set point);
        ``None`` otherwise.
    diverged : bool
        True if the run ended early on a :class:`DivergenceError`.
    divergence : str or None
        Its message.
    reference : Reference
    meta : dict
        Controller, plant and loop settings.
    """

    t_s: np.ndarray
    x_m: np.ndarray
    xd_m_per_s: np.ndarray
    xr_m: np.ndarray
    xrd_m_per_s: np.ndarray
    xrdd_m_per_s2: np.ndarray
    pressure_cmd_pa: np.ndarray
    pressure_pa: np.ndarray
    muscle_force_n: np.ndarray
    disturbance_estimate_n: np.ndarray
    disturbance_true_n: np.ndarray
    reference: Reference
    diverged: bool = False
    divergence: str | None = None
    divergence_time_s: float = math.nan
    meta: dict = field(default_factory=dict)
    x_measured_m: np.ndarray | None = None
    xd_measured_m_per_s: np.ndarray | None = None
    chamber_pressure_pa: np.ndarray | None = None

    @property
    def error_m(self) -> np.ndarray:
        """Tracking error ``e = x - xr`` [m]."""
        return self.x_m - self.xr_m

    def metrics(self, t_start_s: float = 1.0) -> TrackingMetrics:
        """Metrics of :mod:`pm_mujoco.core.metrics` over ``t >= t_start_s``."""
        return tracking_metrics(
            self.t_s,
            self.x_m,
            self.xr_m,
            self.pressure_pa,
            t_start_s=t_start_s,
            step=step_spec(self.reference),
        )

    def transient(self, window_s: float = TRANSIENT_WINDOW_S) -> TransientMetrics:
        """The start transient of :func:`pm_mujoco.core.metrics.transient_metrics` (first second)."""
        return transient_metrics(
            self.t_s,
            self.x_m,
            self.xr_m,
            self.pressure_pa,
            supply_pa=(self.meta["pressure_min_pa"], self.meta["pressure_max_pa"]),
            window_s=window_s,
        )

    def to_csv(self, path: str | Path) -> Path:
        """Write all recorded channels as CSV (header names carry the units).

        The measured channels ``x_measured_m``, ``xd_measured_m_per_s`` are appended when the
        run used a sensor, then ``chamber_pressure_pa`` on a profile with a chamber.
        """
        path = Path(path)
        names = [name for name, _ in _FIELDS]
        if self.x_measured_m is not None:
            names += ["x_measured_m", "xd_measured_m_per_s"]
        if self.chamber_pressure_pa is not None:
            names.append("chamber_pressure_pa")
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(names)
            columns = [getattr(self, name) for name in names]
            for row in zip(*columns, strict=True):
                writer.writerow([repr(float(v)) for v in row])
        return path


def run_closed_loop(
    controller: Controller,
    reference: Reference,
    plant_config: PlantConfig | None = None,
    *,
    backend: str = "native",
    control_rate_hz: float = 100.0,
    duration_s: float = 10.0,
    x0_m: float = 0.0,
    on_divergence: str = "raise",
    record_true_disturbance: bool = False,
    controller_model: MuscleParams | None = None,
    plant: Plant | None = None,
    sensor: Sensor | None = None,
    rig: Rig | None = None,
    physics: str | RealisticPhysics | None = "seed",
) -> Trajectory:
    """Run ``controller`` against the MuJoCo plant and record the run.

    Parameters
    ----------
    controller : Controller
        Its ``dt_s`` must equal ``1/control_rate_hz``. It is ``reset()`` first.
    reference : Reference
        The trajectory to track, ``xr(t)`` [m].
    plant_config : PlantConfig, optional
        The simulated plant (default ``PlantConfig()``: set C, Coulomb 2 N, viscous 5 N*s/m).
    backend : {"native", "hook"}
        Force path.
    control_rate_hz : float
        Controller rate [Hz] (default 100); the period must be a whole number of physics steps.
    duration_s : float
        Simulated time [s], in (0, 1e5]; samples at ``0, T, ..., duration``.
    x0_m : float
        Initial contraction [m] (at rest).
    on_divergence : {"raise", "return"}
        Raise :class:`DivergenceError`, or return the trajectory up to that point with
        ``diverged=True``.
    record_true_disturbance : bool
        Also record the true lumped disturbance ``w`` [N]: the force on the mass that the
        controller's model (``controller_model``, default the controller's own ``model``
        or set C) does not explain: plant muscle force minus model muscle force, plus viscous
        and Coulomb friction and end-stop forces. Costs one ``mj_forward`` per sample.
    controller_model : MuscleParams, optional
        Model used for ``disturbance_true_n``.
    plant : Plant, optional
        Reuse an existing plant (must match ``plant_config`` and ``backend`` if given).
    sensor : Sensor, optional
        What the controller measures (:mod:`pm_mujoco.core.sensing`). ``None`` (default): the exact
        state. With a sensor the controller gets its reading (a fresh seeded stream per run,
        so the same sensor gives the same noise every run); ``x_m``/``xd_m_per_s`` still
        record the true state and ``x_measured_m``/``xd_measured_m_per_s`` the reading.
    rig : Rig, optional
        A rig profile (:mod:`pm_mujoco.core.rig_profile`): its sensing (instead of ``sensor``), its valve
        lag (on ``plant_config``) and its start (the equilibrium start moves ``x0_m`` to the
        plant's equilibrium under the controller model's holding pressure at ``x0_m``).
        ``None`` or :data:`pm_mujoco.core.rig_profile.IDEAL`: the ideal loop.
    physics : {"seed", "realistic"} or RealisticPhysics
        The physics profile (:mod:`pm_mujoco.core.physics`). ``"seed"`` (default): the seed's
        model. ``"realistic"``: the command drives a pressure regulator, valve and chamber, and
        the muscle force has hysteresis; it replaces any valve lag (a rig's included).

    Returns
    -------
    Trajectory
    """
    if not isinstance(controller, Controller):
        raise ParameterError("controller", f"must be a controllers.Controller, got {controller!r}")
    if not isinstance(reference, Reference):
        raise ParameterError("reference", f"must be a references.Reference, got {reference!r}")
    if sensor is not None and not isinstance(sensor, Sensor):
        raise ParameterError("sensor", f"must be a pm_mujoco.core.sensing.Sensor or None, got {sensor!r}")
    if on_divergence not in ("raise", "return"):
        raise ParameterError("on_divergence", f"must be 'raise' or 'return', got {on_divergence!r}")
    if not isinstance(record_true_disturbance, bool):
        raise ParameterError("record_true_disturbance", f"must be a bool, got {record_true_disturbance!r}")
    if controller_model is not None and not isinstance(controller_model, MuscleParams):
        raise ParameterError("controller_model", f"must be a MuscleParams or None, got {controller_model!r}")
    rig = check_rig(rig, sensor)
    profile = physics_profile(physics)
    if rig is not None:
        if not rig.senses_exactly:
            sensor = rig.sensor()
        if plant is None:
            plant_config = rig.plant_config(plant_config or PlantConfig())
        elif rig.plant_config(plant.config) != plant.config:
            raise ParameterError("rig", "its valve lag differs from the config of the given `plant`")
    if profile is not None and profile.replaces_valve_lag and plant is None and plant_config is not None:
        plant_config = plant_config.replace(valve_time_constant_s=0.0)  # the chamber replaces the lag
    if plant is None:
        plant = Plant(plant_config, backend=backend)
    elif not isinstance(plant, Plant):
        raise ParameterError("plant", f"must be a pm_mujoco.sim.plant.Plant or None, got {plant!r}")
    elif plant_config is not None and plant_config != plant.config:
        raise ParameterError("plant_config", "differs from the config of the given `plant`")
    config = plant.config
    nsub = control_substeps(control_rate_hz, config.timestep_s)
    period = 1.0 / control_rate_hz
    if abs(controller.dt_s - period) > 1e-12 * period:
        raise ParameterError(
            "controller",
            f"its dt_s ({controller.dt_s:g} s) must equal the control period 1/control_rate_hz ({period:g} s)",
        )
    duration = check_range("duration_s", duration_s, 0.0, 1.0e5, low_open=True, unit="s")
    nsamples = round(duration / period) + 1
    model_params = controller_model or getattr(controller, "model", None) or MuscleParams()

    measure = None
    if sensor is not None:
        measure = sensor.make_stream(period).measure
    p0 = None
    if rig is not None:
        x0_m, p0 = rig.start(config, model_params, x0_m)
    run = run_engine(
        controller,
        PlantLane(plant, profile),
        [reference],
        period_s=period,
        nsub=nsub,
        nsamples=nsamples,
        x0_m=x0_m,
        p0_pa=p0,
        measure=measure,
        disturbance_model=model_params if record_true_disturbance else None,
    )
    lane = run.lanes
    if lane.failure is not None and on_divergence == "raise":
        raise lane.failure
    k = lane.n_samples
    cols = {name: values[0].copy() for name, values in run.channels.items()}
    cols["t_s"] = np.arange(k) * period
    for i, name in enumerate(("xr_m", "xrd_m_per_s", "xrdd_m_per_s2")):
        cols[name] = run.references[0, :k, i].copy()
    meta = run_meta(
        controller.name,
        repr(controller),
        reference,
        config,
        backend=plant.backend,
        control_rate_hz=control_rate_hz,
        duration_s=duration,
        flags=dict(controller.flags),
    )
    if sensor is not None:
        meta["sensor"] = sensor.describe()
    meta["rig"] = (rig or IDEAL).describe()
    if profile is not None:
        meta["physics"] = profile.describe()
    failure = lane.failure
    return Trajectory(
        **cols,
        reference=reference,
        diverged=failure is not None,
        divergence=None if failure is None else str(failure),
        divergence_time_s=math.nan if failure is None else failure.time_s,
        meta=meta,
    )
