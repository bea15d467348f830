"""Load the MJCF model and set its numbers from a :class:`~pm_mujoco.core.params.PlantConfig`.

Two force paths share one MJCF file (``models/pneumatic_muscle.xml``):

``"native"``
    The muscle is MuJoCo's affine ``general`` actuator on the slide joint, ``ctrl = P`` [Pa]:
    ``gainprm = (F1, -K1, -B1)``, ``biasprm = (F0, -K0, -B0)``. Thread- and batch-safe and
    fast, but a single damping set only (no inflation/deflation switch).
``"hook"``
    The actuator's gain and bias are zeroed, so it only carries the pressure (clamped by
    ``ctrlrange`` and, with a valve lag, filtered into ``act``); the force is computed in
    Python by :mod:`pm_mujoco.sim.hook` at every integrator stage and written to
    ``qfrc_applied``. The reference implementation: full feature set.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import mujoco

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import SLIDER_RANGE_M, PlantConfig
from pm_mujoco.sim.hook import callback_free

__all__ = ["BACKENDS", "MODEL_FILENAME", "build_model", "model_path"]

MODEL_FILENAME = "pneumatic_muscle.xml"
BACKENDS = ("native", "hook")

_INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def model_path() -> Path:
    """Path of the packaged MJCF file (works from a wheel as well as a checkout).

    Installed, the MJCF is package data of ``pm_mujoco.models``; imported from a source
    checkout (e.g. ``python -m pytest`` at the repository root) it is ``models/`` beside the
    package.
    """
    try:
        resource = importlib.resources.files("pm_mujoco.models").joinpath(MODEL_FILENAME)
        if resource.is_file():
            return Path(str(resource))
    except ModuleNotFoundError:
        pass
    checkout = Path(__file__).resolve().parents[2] / "models" / MODEL_FILENAME
    if checkout.is_file():
        return checkout
    raise FileNotFoundError(f"{MODEL_FILENAME} is neither installed package data nor in a checkout")


def _padded(values: tuple[float, ...], n: int = 10) -> list[float]:
    return [float(v) for v in values] + [0.0] * (n - len(values))


def build_model(config: PlantConfig | None = None, backend: str = "native") -> mujoco.MjModel:
    """Compile the MJCF model with the numbers of ``config``.

    Parameters
    ----------
    config : PlantConfig, optional
        Plant coefficients, friction, pressure limits, valve lag, physics step. Default:
        ``PlantConfig()`` (set C, Coulomb 2 N, viscous 5 N*s/m, 0..600 kPa, RK4 at 1 ms).
    backend : {"native", "hook"}
        Force path, see the module docstring.

    Returns
    -------
    mujoco.MjModel

    Raises
    ------
    ValueError
        Unknown backend, or the native path asked for separate inflation/deflation damping.
    """
    config = PlantConfig() if config is None else config
    if backend not in BACKENDS:
        raise ParameterError("backend", f"must be one of {', '.join(BACKENDS)}, got {backend!r}")
    mp = config.muscle
    if backend == "native" and not mp.symmetric_damping:
        raise ParameterError(
            "backend", "the native path has one damping set; separate inflation/deflation damping needs backend='hook'"
        )
    spec = mujoco.MjSpec.from_file(str(model_path()))
    spec.option.timestep = config.timestep_s
    spec.option.integrator = _INTEGRATORS[config.integrator]
    spec.option.gravity = [0.0, 0.0, -mp.gravity_m_per_s2]

    joint = spec.joint("slider")
    joint.frictionloss = config.coulomb_friction_n
    joint.damping = [config.viscous_friction_ns_per_m, 0.0, 0.0]
    joint.range = list(SLIDER_RANGE_M)
    spec.geom("load_mass").mass = mp.mass_kg

    act = spec.actuator("muscle")
    act.ctrlrange = [config.pressure_min_pa, config.pressure_max_pa]
    if backend == "native":
        act.gainprm = _padded((mp.F1, -mp.K1, -mp.B1))
        act.biasprm = _padded((mp.F0, -mp.K0, -mp.B0))
        if config.tension_only:
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [0.0, 1.0e10]
    else:
        act.gainprm = _padded(())
        act.biasprm = _padded(())
    if config.valve_time_constant_s > 0.0:
        # filterexact is exact under Euler/implicit, but MuJoCo's RK4 applies its exact update
        # to the RK4-averaged act_dot: the lag comes out ~2.5 % too fast (0.9 % pressure error
        # at tau = 20 ms, 1 ms). RK4 integrates the plain linear filter to ~1e-8 instead.
        rk4 = config.integrator == "RK4"
        act.dyntype = mujoco.mjtDyn.mjDYN_FILTER if rk4 else mujoco.mjtDyn.mjDYN_FILTEREXACT
        act.dynprm = _padded((config.valve_time_constant_s,))
    # MuJoCo resets a diverging simulation silently (mjWARN_BADQACC) unless told not to: with
    # the reset disabled, a divergence leaves a non-finite or out-of-range state, which the
    # closed loop's safety stop reports.
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    with callback_free():  # MuJoCo cannot compile while a Python callback is installed
        return spec.compile()
