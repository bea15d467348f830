"""Robustness margins of the shipped presets: how much delay, valve lag and noise each tolerates.

For every shipped preset (:data:`SHIPPED`) and plant set C, C1, C2, starting from the
preset's own profile (the ideal loop for ``paper``/``100hz``, :data:`pm_mujoco.core.rig_profile.RIG` for
``rig``) and changing one knob at a time while the controller keeps its design:

``delay_samples``
    The largest position delay [control samples] at which the loop is still stable: the
    sampled-data spectral radius (:func:`pm_mujoco.design.linear_loop.fast_spectral_radii`, or
    with ``radius="simulator"`` :func:`pm_mujoco.design.stability.lane_spectral_radii`; both
    include the sensor's delay, the valve and the controller's states) is below 1 at every
    operating point of :data:`pm_mujoco.design.tuning.OPERATING_POINTS_M`. Delays are tried from
    the profile's own upward, to :data:`pm_mujoco.core.sensing.MAX_DELAY_SAMPLES`.
``valve_lag_ms``
    The largest first-order chamber-pressure time constant [ms] up to which the radius stays
    below 1: lags of :data:`LAG_GRID_S` above the profile's own are scanned upward, and the
    step from the last stable to the first unstable one is bisected (to
    :data:`LAG_TOLERANCE_S`). A much slower valve can be stable again; the first loss counts.
``noise_um``
    The largest white position-noise standard deviation [um] at which the seed's sine (10 s,
    default friction) runs without a safety stop, by bisection on its logarithm (to a factor
    :data:`NOISE_FACTOR`) between the profile's noise and 1 mm. Noise is not in a
    linearisation, so this one is measured by rollouts; the velocity the controller gets is
    its profile's (exact for the ideal presets, so the noise alone is measured; estimated on
    the rig).

A margin reads ``None`` when the loop is already unstable at the profile's own value, and the
upper end of the search when it is stable there too (reported with ``>=``).

Physics profiles
----------------
With ``physics`` (:mod:`pm_mujoco.core.physics`) the plant is that profile's, as in a rollout
(a chamber replaces the profile's valve lag), and the radii come from the simulator's period
map (:func:`~pm_mujoco.design.stability.lane_spectral_radii`, whose state then holds the
chamber's pressure and the regulator's integral, and whose hysteresis is linearised with its
play operators stuck; see its Notes). The delay and noise margins are defined as above.
The valve-lag margin does not apply: a chamber replaces the first-order lag, and the
hysteresis alone takes none (:func:`pm_mujoco.sim.engine` refuses a lag with it);
:attr:`Margin.valve_lag_applies` is then ``False`` and the table says ``n/a``. The presets
whose profile has a valve lag (``rig``) do not run on the hysteresis alone (a
``ParameterError``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from controllers import make_controller
from controllers.presets import FRICTION_KINDS
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import PlantConfig, muscle_set
from pm_mujoco.core.physics import physics_profile
from pm_mujoco.core.references import Sine
from pm_mujoco.core.rig_profile import IDEAL, RIG, Rig
from pm_mujoco.core.sensing import MAX_DELAY_SAMPLES, Sensor
from pm_mujoco.design.linear_loop import fast_spectral_radii
from pm_mujoco.design.stability import lane_spectral_radii
from pm_mujoco.design.tuning import OPERATING_POINTS_M, RADIUS_METHODS
from pm_mujoco.sim.rollout import run_closed_loop

__all__ = [
    "LAG_TOLERANCE_S",
    "MAX_LAG_S",
    "NOISE_FACTOR",
    "SHIPPED",
    "Margin",
    "format_table",
    "margins",
    "preset_profile",
]

#: Every shipped (controller kind, preset) pair.
SHIPPED: tuple[tuple[str, str], ...] = (
    ("ndobc", "paper"),
    ("ndobc", "100hz"),
    ("ndobc-no-observer", "100hz"),
    ("pid", "100hz"),
    ("pid-plain", "100hz"),
    ("ndobc", "rig"),
    ("pid", "rig"),
    ("adrc", "rig"),
)
#: Upper end of the valve-lag search [s].
MAX_LAG_S = 0.2
#: Resolution of the valve-lag bisection [s].
LAG_TOLERANCE_S = 2.5e-4
#: Valve lags scanned before the bisection [s].
LAG_GRID_S = (
    0.5e-3,
    1e-3,
    1.5e-3,
    2e-3,
    3e-3,
    4e-3,
    5e-3,
    6e-3,
    8e-3,
    0.010,
    0.012,
    0.015,
    0.020,
    0.025,
    0.030,
    0.040,
    0.050,
    0.070,
    0.100,
    0.150,
    0.200,
)
#: Upper end of the noise search [m].
MAX_NOISE_M = 1.0e-3
#: Resolution of the noise bisection (ratio of the bracket's ends).
NOISE_FACTOR = 1.1
_SETS = ("C", "C1", "C2")


@dataclass(frozen=True)
class Margin:
    """The margins of one preset on one plant set (see the module docstring).

    Attributes
    ----------
    controller, preset, plant : str
    nominal_radius : float
        Worst spectral radius over the operating points in the preset's own profile.
    delay_samples : int or None
    delay_at_limit : bool
        The delay search reached its upper end still stable.
    valve_lag_ms : float or None
    valve_lag_at_limit : bool
    noise_um : float or None
    noise_at_limit : bool
    physics : str
        The physics profile's name (:data:`pm_mujoco.core.physics.PHYSICS_PROFILES`).
    valve_lag_applies : bool
        Whether the plant has a first-order valve lag to vary (not with a chamber, which
        replaces it, nor with the hysteresis alone, which takes none); ``valve_lag_ms`` is
        ``None`` when it does not.
    """

    controller: str
    preset: str
    plant: str
    nominal_radius: float
    delay_samples: int | None
    delay_at_limit: bool
    valve_lag_ms: float | None
    valve_lag_at_limit: bool
    noise_um: float | None
    noise_at_limit: bool
    physics: str = "seed"
    valve_lag_applies: bool = True

    def to_dict(self) -> dict:
        """JSON-safe fields."""
        out = asdict(self)
        out["nominal_radius"] = self.nominal_radius if math.isfinite(self.nominal_radius) else None
        return out


def preset_profile(preset: str) -> Rig:
    """The profile a preset is designed for: :data:`RIG` for ``rig``, else :data:`IDEAL`."""
    return RIG if preset == "rig" else IDEAL


def _sensor(profile: Rig, delay: int, noise_m: float | None = None) -> Sensor | None:
    if profile.is_ideal:
        if delay == 0 and not noise_m:
            return None
        return Sensor(delay_samples=delay, position_noise_std_m=noise_m or 0.0, velocity="exact")
    changes = {"delay_samples": delay}
    if noise_m is not None:
        changes["position_noise_std_m"] = noise_m
    return profile.replace(**changes).sensor()


def _worst_radius(controller, configs: Sequence[PlantConfig], sensor, method: str = "fast", physics=None) -> np.ndarray:
    """Worst radius over the operating points, per config (``method`` as :func:`margins`'s ``radius``;
    ``physics`` a profile, simulator only)."""
    points = OPERATING_POINTS_M
    plants, refs = [c for c in configs for _ in points], [x for _ in configs for x in points]
    if method == "fast":
        radii = fast_spectral_radii(controller, plants, refs, sensor=sensor)
    else:
        radii = lane_spectral_radii(controller, plants, refs, sensor=sensor, physics=physics)
    return radii.reshape(len(configs), len(points)).max(axis=1)


def margins(
    shipped: Sequence[tuple[str, str]] = SHIPPED,
    plants: Sequence[str] = _SETS,
    *,
    progress: Callable[[str], object] | None = None,
    radius: str | None = None,
    friction=None,
    physics=None,
) -> list[Margin]:
    """The margins of each ``(controller, preset)`` on each plant set.

    Parameters
    ----------
    shipped : sequence of (str, str)
        Controller kinds and presets (default :data:`SHIPPED`).
    plants : sequence of {"C", "C1", "C2"}
    progress : callable, optional
        Receives one line per preset when it is done.
    radius : {"fast", "simulator"}, optional
        How the spectral radii are computed: without the simulator
        (:func:`pm_mujoco.design.linear_loop.fast_spectral_radii`, the default on the seed's
        physics) or by linearising through it (:func:`pm_mujoco.design.stability.lane_spectral_radii`,
        the default and the only method on another physics profile); the two agree to about
        2e-6.
    friction : pm_mujoco.core.friction.FrictionModel, optional
        Friction in the controllers' model (for the kinds with a model along the reference,
        ``controllers.presets.FRICTION_KINDS``); default None: none. It is a function of the
        reference only, so it leaves the radii at a hold unchanged and moves the noise margin.
    physics : {"seed", "realistic", "chamber", "hysteresis"} or RealisticPhysics, optional
        The plant's physics profile (default the seed's); see the module docstring.

    Raises
    ------
    ParameterError
        A ``radius`` not in ``RADIUS_METHODS`` or ``"fast"`` with a physics profile; a preset
        whose profile has a valve lag on the hysteresis alone.
    """
    ph = physics_profile(physics)
    if radius is None:
        radius = "fast" if ph is None else "simulator"
    if radius not in RADIUS_METHODS:
        raise ParameterError("radius", f"must be one of {', '.join(RADIUS_METHODS)}, got {radius!r}")
    if ph is not None and radius != "simulator":
        raise ParameterError(
            "radius", f"the period map without the simulator has no chamber or hysteresis ({ph.name}): use 'simulator'"
        )
    for kind, preset in shipped:
        if ph is not None and not ph.replaces_valve_lag and preset_profile(preset).valve_time_constant_s > 0.0:
            raise ParameterError(
                "physics",
                f"{ph.name!r} takes no valve lag, and the {preset!r} preset's profile has one ({kind}); "
                "'realistic' or 'chamber' replace the lag by a chamber",
            )
    out: list[Margin] = []
    for kind, preset in shipped:
        profile = preset_profile(preset)
        own = friction if kind in FRICTION_KINDS else None
        controller = make_controller(kind, preset=preset, rig=profile, friction=own)
        # with a chamber, lane_spectral_radii and run_closed_loop each replace the profile's valve lag
        base = [profile.plant_config(PlantConfig(muscle=muscle_set(p))) for p in plants]
        nominal = _worst_radius(controller, base, _sensor(profile, profile.delay_samples), radius, ph)
        stable0 = nominal < 1.0
        delay, delay_top = _delay_margin(controller, profile, base, stable0, radius, ph)
        if ph is None:
            lag, lag_top = _lag_margin(controller, profile, base, stable0, radius)
        else:  # no first-order lag to vary: the chamber replaces it, the hysteresis alone takes none
            lag, lag_top = np.full(len(base), math.nan), np.zeros(len(base), dtype=bool)
        noise, noise_top = _noise_margin(controller, profile, base, stable0, ph)
        for i, plant in enumerate(plants):
            out.append(
                Margin(
                    controller=kind,
                    preset=preset,
                    plant=plant,
                    nominal_radius=float(nominal[i]),
                    delay_samples=None if delay[i] < 0 else int(delay[i]),
                    delay_at_limit=bool(delay_top[i]),
                    valve_lag_ms=None if not math.isfinite(lag[i]) else float(lag[i]) * 1e3,
                    valve_lag_at_limit=bool(lag_top[i]),
                    noise_um=None if not math.isfinite(noise[i]) else float(noise[i]) * 1e6,
                    noise_at_limit=bool(noise_top[i]),
                    physics="seed" if ph is None else ph.name,
                    valve_lag_applies=ph is None,
                )
            )
        if progress is not None:
            progress(f"{kind} ({preset}) done")
    return out


def _delay_margin(controller, profile: Rig, base, stable0, method: str, physics=None):
    best = np.where(stable0, profile.delay_samples, -1)
    live = stable0.copy()
    for d in range(profile.delay_samples + 1, MAX_DELAY_SAMPLES + 1):
        if not live.any():
            break
        radius = _worst_radius(controller, base, _sensor(profile, d), method, physics)
        ok = live & (radius < 1.0)
        best = np.where(ok, d, best)
        live = ok
    return best, live & (best == MAX_DELAY_SAMPLES)


def _lag_margin(controller, profile: Rig, base, stable0, method: str):
    """Scan :data:`LAG_GRID_S` upward from the profile's lag; bisect between the last stable and
    the first unstable value (a slow enough valve can be stable again: the first loss counts)."""
    n = len(base)
    sensor = _sensor(profile, profile.delay_samples)
    grid = [t for t in LAG_GRID_S if t > profile.valve_time_constant_s]
    configs = [c.replace(valve_time_constant_s=t) for t in grid for c in base]
    stable = (_worst_radius(controller, configs, sensor, method) < 1.0).reshape(len(grid), n)
    lo = np.full(n, profile.valve_time_constant_s if profile.valve_time_constant_s > 0.0 else 0.0)
    hi = np.full(n, math.nan)
    for i in range(n):
        for j, t in enumerate(grid):
            if not stable[j, i]:
                hi[i] = t
                break
            lo[i] = t
    todo = np.isfinite(hi)
    while np.any(todo & (hi - lo > LAG_TOLERANCE_S)):
        mid = np.where(todo, 0.5 * (lo + hi), MAX_LAG_S)
        probe = np.maximum(mid, 0.5e-3)  # RK4 needs a lag of at least half a physics step
        radius = _worst_radius(
            controller,
            [c.replace(valve_time_constant_s=float(t)) for c, t in zip(base, probe, strict=True)],
            sensor,
            method,
        )
        ok = radius < 1.0
        lo = np.where(todo & ok, mid, lo)
        hi = np.where(todo & ~ok, mid, hi)
    at_top = stable0 & ~todo
    return np.where(stable0, lo, math.nan), at_top


def _survives(controller, profile: Rig, config: PlantConfig, noise_m: float, physics=None) -> bool:
    sensor = _sensor(profile, profile.delay_samples, noise_m)
    rig = None if profile.is_ideal else profile.replace(position_noise_std_m=noise_m)
    traj = run_closed_loop(
        controller,
        Sine(),
        config,
        sensor=sensor if rig is None else None,
        rig=rig,
        on_divergence="return",
        physics=physics,
    )
    return not traj.diverged


def _noise_margin(controller, profile: Rig, base, stable0, physics=None):
    out, top = np.full(len(base), math.nan), np.zeros(len(base), dtype=bool)
    for i, config in enumerate(base):
        if not stable0[i]:
            continue
        lo = max(profile.position_noise_std_m, 1e-8)
        if not _survives(controller, profile, config, lo, physics):
            continue
        if _survives(controller, profile, config, MAX_NOISE_M, physics):
            out[i], top[i] = MAX_NOISE_M, True
            continue
        hi = MAX_NOISE_M
        while hi / lo > NOISE_FACTOR:
            mid = math.sqrt(lo * hi)
            if _survives(controller, profile, config, mid, physics):
                lo = mid
            else:
                hi = mid
        out[i] = lo
    return out, top


def _cell(value, at_limit: bool, fmt: str) -> str:
    if value is None:
        return "unstable"
    text = format(value, fmt)
    return f">= {text}" if at_limit else text


def format_table(rows: list[Margin]) -> str:
    """The margins as a Markdown table (one row per preset and plant).

    Rows on a physics profile other than the seed's get a ``physics`` column, and their
    valve-lag cell reads ``n/a (chamber)`` or ``n/a (no lag)`` (:attr:`Margin.valve_lag_applies`).
    """
    physics = any(m.physics != "seed" for m in rows)
    extra = (" physics |", "---|") if physics else ("", "")
    lines = [
        f"| controller | preset | plant |{extra[0]} radius (own profile) | delay [samples] | valve lag [ms] "
        "| noise [um] |",
        f"|---|---|---|{extra[1]}---|---|---|---|",
    ]
    for m in rows:
        if m.valve_lag_applies:
            lag = _cell(m.valve_lag_ms, m.valve_lag_at_limit, ".1f")
        else:
            lag = "n/a (no lag)" if m.physics == "hysteresis" else "n/a (chamber)"
        column = f" {m.physics} |" if physics else ""
        lines.append(
            f"| {m.controller} | {m.preset} | {m.plant} |{column} {m.nominal_radius:.3f} | "
            f"{_cell(m.delay_samples, m.delay_at_limit, 'd')} | {lag} | {_cell(m.noise_um, m.noise_at_limit, '.3g')} |"
        )
    return "\n".join(lines)
