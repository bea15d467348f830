"""One gain-tuning procedure for every controller, so that comparisons are fair.

Procedure (run by ``pm-mujoco tune``, :mod:`pm_mujoco.jobs.tune`, and through it by
``scripts/design_100hz_preset.py`` for NDOBC and ``scripts/tune_pid.py`` for PID; for set C,
the model of the shipped gains, as written below, for another model about that model):

1. **Stable on every corner first.** A candidate's sampled-data spectral radius
   (:func:`pm_mujoco.design.stability.sampled_data_stability`'s, computed without the simulator by
   :func:`pm_mujoco.design.linear_loop.fast_spectral_radii` unless :data:`RADIUS_METHOD` says
   ``"simulator"``) is computed on all 64 corners of the
   box where each Table 1 coefficient is independently +-10 %, at the operating points
   ``OPERATING_POINTS_M`` (2, 15 and 30 mm: the sine's range, where K(P) and B(P) differ); a
   candidate whose worst radius exceeds the radius limit (first 0.95, a margin below 1) is
   penalised out.
2. **Then best on the scenario.** Among those, minimise the worst sine-tracking RMS [mm]
   (``0.015 sin(3t) + 0.015`` m, 10 s, metrics over t >= 1 s, default friction) over the
   plant sets C, C1 and C2, with the controller's model set C.
3. Nelder-Mead (scipy) on the base-10 logarithm of the gains from a documented start,
   deterministic.
4. **Verified in the full nonlinear simulation.** The linear margin does not see large-signal
   events (with the pressure saturated above 263 kPa, K(P) < 0 and the plant itself runs away
   to an end stop). The evaluated candidates are taken in order of cost and each is rolled
   out on both seed references (the sine and the 15 mm step), with friction, on all 64
   corners; the first with no diverged run and, per reference, no corner far worse than the
   rest (worst corner RMS at most ``CORNER_SPREAD_LIMIT`` = 5 times the median plus
   ``CORNER_RMS_FLOOR_MM`` = 0.01 mm: a corner near a limit cycle) is the result.
5. **Backing off the margin.** If none of the best ``max_verifications`` candidates passes,
   steps 2-4 are repeated from the same start with the next, tighter radius limit of
   ``RADIUS_LIMITS`` (0.95, 0.90, ..., 0.75): the linear margin is raised until the nonlinear
   simulation agrees. Every controller goes through the same steps and limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from controllers import Controller
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import COEFFICIENT_NAMES, MuscleParams, PlantConfig, corner_params, muscle_set
from pm_mujoco.core.references import Reference, Sine, Step
from pm_mujoco.core.rig_profile import Rig
from pm_mujoco.design.linear_loop import fast_spectral_radii
from pm_mujoco.design.stability import lane_spectral_radii
from pm_mujoco.sim.batch import run_closed_loop_batch

__all__ = [
    "CORNER_RMS_FLOOR_MM",
    "CORNER_SPREAD_LIMIT",
    "COST_SCALES",
    "OPERATING_POINTS_M",
    "RADIUS_LIMIT",
    "RADIUS_LIMITS",
    "RADIUS_METHOD",
    "RADIUS_METHODS",
    "TuningResult",
    "corner_radii",
    "corner_rollouts",
    "cost_plants",
    "scenario_cost",
    "tune",
]

#: Largest accepted spectral radius on any corner (the first limit tried).
RADIUS_LIMIT = 0.95
#: The radius limits tried in turn until a candidate passes the nonlinear verification.
RADIUS_LIMITS = (0.95, 0.90, 0.85, 0.80, 0.75)
#: Largest accepted ratio of the worst to the median corner RMS in the verification.
CORNER_SPREAD_LIMIT = 5.0
#: Absolute allowance added to the spread limit [mm] (step medians can be ~1e-3 mm).
CORNER_RMS_FLOOR_MM = 0.01
#: Constant references at which the loop is linearised [m].
OPERATING_POINTS_M = (0.002, 0.015, 0.030)
#: Factors on every coefficient of the model giving the cost's plants (set C -> C, C1, C2).
COST_SCALES = (1.0, 0.9, 1.1)
#: How :func:`corner_radii` linearises: without the simulator (``"fast"``) or through it.
RADIUS_METHODS = ("fast", "simulator")
#: :func:`corner_radii`'s default method.
RADIUS_METHOD = "fast"


@dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune`.

    Attributes
    ----------
    gains : dict
    cost_mm : float
        Worst sine RMS over :func:`cost_plants` (C, C1, C2 for set C) [mm].
    worst_radius : float
        Worst corner spectral radius.
    radius_limit : float
        The radius limit under which the result was found.
    evaluations : int
        Nelder-Mead evaluations.
    rejected : int
        Distinct better-cost candidates rejected by the verification (a diverged corner
        rollout or the spread rule), each counted once over all radius limits.
    corner_median_rms_mm, corner_worst_rms_mm : float
        Sine RMS over the 64 corner rollouts with friction [mm].
    step_corner_median_rms_mm, step_corner_worst_rms_mm : float
        The same for the 15 mm step [mm].
    runs : tuple of (str, str, bool, float)
        The verification of the result: (reference name, corner label, diverged, RMS [mm])
        for every reference and corner, as :func:`corner_rollouts` returns them.
    """

    gains: dict[str, float]
    cost_mm: float
    worst_radius: float
    radius_limit: float
    evaluations: int
    rejected: int
    corner_median_rms_mm: float
    corner_worst_rms_mm: float
    step_corner_median_rms_mm: float
    step_corner_worst_rms_mm: float
    runs: tuple[tuple[str, str, bool, float], ...] = ()

    def summary(self) -> str:
        """A few lines for the terminal: the gains and every number the choice rests on."""
        return (
            f"chosen: {self.gains}\n  worst sine RMS over the model x1/x0.9/x1.1 (C/C1/C2 for set C) "
            f"{self.cost_mm:.5f} mm, worst corner radius "
            f"{self.worst_radius:.4f} (limit {self.radius_limit:.2f}), {self.evaluations} evaluations, "
            f"{self.rejected} candidates rejected in verification\n  64-corner rollouts with friction: sine RMS median "
            f"{self.corner_median_rms_mm:.4f} mm, worst {self.corner_worst_rms_mm:.4f} mm; step RMS median "
            f"{self.step_corner_median_rms_mm:.4g} mm, worst {self.step_corner_worst_rms_mm:.4g} mm"
        )


#: Compiled models by plant, shared by every evaluation of a tuning run (the corners recur).
_MODELS: dict = {}
#: The radius batches by plants (:func:`~pm_mujoco.design.stability.lane_spectral_radii`'s ``lane_cache``).
_LANES: dict = {}


def corner_radii(
    make: Callable[[], Controller],
    config: PlantConfig | None = None,
    chord: dict | None = None,
    model: MuscleParams | None = None,
    rig: Rig | None = None,
    *,
    method: str | None = None,
) -> list[float]:
    """Worst spectral radius over ``OPERATING_POINTS_M`` on each of the 64 corners.

    The corners are those of the +-10 % box about ``model`` (default set C).

    Coulomb friction is excluded from the linearisation (see :mod:`pm_mujoco.design.stability`).
    ``chord``, a dict kept by the caller between calls (as :func:`tune` does), carries the
    last call's Jacobians to start the next call's fixed-point search (it saves one batched
    Jacobian per call; the radii come from fresh Jacobians either way). With a ``rig``, the
    linearisation includes its valve lag and its sensor's delay and differencing
    (:mod:`pm_mujoco.design.stability`).

    ``method`` (default :data:`RADIUS_METHOD`) is ``"fast"``, the period map without the
    simulator (:func:`~pm_mujoco.design.linear_loop.fast_spectral_radii`: about a hundred times
    faster, the same radii to ~2e-6), or ``"simulator"``, the map linearised through MuJoCo,
    all 192 linearisations as lanes of one batch
    (:func:`~pm_mujoco.design.stability.lane_spectral_radii`). Either way ``chord`` receives
    the Jacobians.
    """
    method = RADIUS_METHOD if method is None else method
    if method not in RADIUS_METHODS:
        raise ParameterError("method", f"must be one of {', '.join(RADIUS_METHODS)}, got {method!r}")
    base = config or PlantConfig()
    if rig is not None:
        base = rig.plant_config(base)
    plants = [base.replace(muscle=params) for _label, params in corner_params(model)]
    points = len(OPERATING_POINTS_M)
    pair_plants = [p for p in plants for _ in range(points)]
    pair_refs = [xr for _ in plants for xr in OPERATING_POINTS_M]
    sensor = None if rig is None or rig.senses_exactly else rig.sensor()
    if method == "fast":
        radii, jac = fast_spectral_radii(make(), pair_plants, pair_refs, sensor=sensor, return_jacobians=True)
    else:
        radii, jac = lane_spectral_radii(
            make(),
            pair_plants,
            pair_refs,
            nthread=None,
            model_cache=_MODELS,
            lane_cache=_LANES,
            chord_jacobian=None if chord is None else chord.get("jacobian"),
            return_jacobians=True,
            sensor=sensor,
        )
    if chord is not None:
        chord["jacobian"] = jac
    return [float(r) for r in radii.reshape(len(plants), points).max(axis=1)]


def cost_plants(model: MuscleParams | None = None) -> list[MuscleParams]:
    """The plants of the cost: ``model`` and ``model`` with every coefficient x0.9 and x1.1.

    For set C (the default) these are exactly the seed's sets C, C1 and C2.
    """
    base = model or muscle_set("C")
    return [base.scaled(**dict.fromkeys(COEFFICIENT_NAMES, scale)) for scale in COST_SCALES]


def scenario_cost(
    make: Callable[[], Controller],
    duration_s: float = 10.0,
    *,
    model: MuscleParams | None = None,
    control_rate_hz: float = 100.0,
    progress: Callable[[int], object] | None = None,
    rig: Rig | None = None,
) -> float:
    """Worst sine RMS [mm] over the :func:`cost_plants` of ``model`` (default C, C1, C2; inf if a
    run diverges); one batch, on ``rig`` (default the ideal loop). ``progress`` is called after
    every control period."""
    plants = [PlantConfig(muscle=params) for params in cost_plants(model)]
    result = run_closed_loop_batch(
        make(),
        Sine(),
        plants,
        progress=progress,
        model_cache=_MODELS,
        nthread=None,
        duration_s=duration_s,
        control_rate_hz=control_rate_hz,
        rig=rig,
    )
    if result.diverged.any():
        return math.inf
    return max(result.metrics(i).rms_mm for i in range(result.n))


def corner_rollouts(
    make: Callable[[], Controller],
    duration_s: float = 10.0,
    stop_at_divergence: bool = False,
    references: Sequence[Reference] = (Sine(),),
    *,
    model: MuscleParams | None = None,
    control_rate_hz: float = 100.0,
    progress: Callable[[int], object] | None = None,
    rig: Rig | None = None,
    config: PlantConfig | None = None,
) -> list[tuple[str, str, bool, float]]:
    """Rollouts with friction on all 64 corners: (reference name, corner, diverged, rms_mm).

    The corners are those of the +-10 % box about ``model`` (default set C). Every reference
    and corner runs as a lane of one batch. With ``stop_at_divergence`` the batch ends as soon
    as a run fails, and the list holds only the failed run(s). ``progress`` is called after
    every control period. The runs are on ``rig`` (default the ideal loop), with ``config``'s
    friction and supply (default ``PlantConfig()``).
    """
    corners = list(corner_params(model))
    refs = [r for r in references for _ in corners]
    base = config or PlantConfig()
    plants = [base.replace(muscle=params) for _ in references for _label, params in corners]
    runs = [(r.name, label) for r in references for label, _params in corners]
    result = run_closed_loop_batch(
        make(),
        refs,
        plants,
        stop_at_first_failure=stop_at_divergence,
        progress=progress,
        model_cache=_MODELS,
        nthread=None,
        duration_s=duration_s,
        control_rate_hz=control_rate_hz,
        rig=rig,
    )
    if stop_at_divergence and result.diverged.any():
        return [(*runs[i], True, math.nan) for i in np.flatnonzero(result.diverged)]
    return [
        (name, label, bool(result.diverged[i]), math.nan if result.diverged[i] else result.metrics(i).rms_mm)
        for i, (name, label) in enumerate(runs)
    ]


_VERIFY = (Sine(), Step())


def _spread_ok(runs: list[tuple[str, str, bool, float]]) -> tuple[bool, str]:
    """The spread rule per reference; returns (ok, one-line verdict)."""
    verdicts, ok = [], True
    for name in dict.fromkeys(r[0] for r in runs):
        rms = np.array([r[3] for r in runs if r[0] == name])
        median, worst = float(np.median(rms)), float(np.max(rms))
        passed = worst <= CORNER_SPREAD_LIMIT * median + CORNER_RMS_FLOOR_MM
        ok &= passed
        verdicts.append(f"{name} median {median:.4g} worst {worst:.4g} mm{'' if passed else ' (spread)'}")
    return ok, "; ".join(verdicts)


def tune(
    factory: Callable[[dict[str, float]], Controller],
    start: dict[str, float],
    *,
    max_evaluations: int = 40,
    log: Callable[[str], None] | None = None,
    fixed: dict[str, float] | None = None,
    names: Sequence[str] | None = None,
    max_verifications: int = 10,
    radius_limits: Sequence[float] = RADIUS_LIMITS,
    model: MuscleParams | None = None,
    control_rate_hz: float = 100.0,
    memo: Callable[[str, tuple[float, ...], Callable[[], dict]], dict] | None = None,
    progress: Callable[[int], object] | None = None,
    rig: Rig | None = None,
) -> TuningResult:
    """Tune the gains ``names`` (default all of ``start``) by the module's procedure.

    Parameters
    ----------
    factory : callable
        ``factory(gains) -> Controller``, a fresh controller for a gain dict (its model
        should be ``model``, its period ``1/control_rate_hz``).
    start : dict
        Starting gains (all > 0).
    max_evaluations : int
        Nelder-Mead budget per radius limit.
    log : callable, optional
        Receives one progress line per evaluation and verification.
    fixed : dict, optional
        Gains held constant.
    names : sequence of str, optional
        The gains searched (default all of ``start``).
    max_verifications : int
        How many candidates (best cost first) may be verified per radius limit.
    radius_limits : sequence of float
        The radius limits tried in turn (largest first); see the module docstring.
    model : MuscleParams, optional
        The muscle tuned for (default set C): the corners are the +-10 % box about it and
        the cost's plants are :func:`cost_plants` of it.
    control_rate_hz : float
        Control rate of the rollouts [Hz] (the radii use the controller's ``dt_s``).
    memo : callable, optional
        ``memo(what, key, compute) -> dict``: every radius, cost and verification goes
        through it, in the order the search needs them (``what`` is ``"radius"``, ``"cost"``
        or ``"verify"``, ``key`` the candidate's log-gains, ``compute()`` the payload). A
        checkpoint returns a stored payload instead of computing it
        (:mod:`pm_mujoco.jobs.tune`); the search is deterministic, so the result is the
        same to the bit.
    progress : callable, optional
        Called with ``1`` after every control period of the rollouts (it may raise to
        abandon the search, e.g. on a stop request).
    rig : Rig, optional
        Tune for this rig profile: every step (radii, cost, verification) runs on it.

    Raises
    ------
    RuntimeError
        If no candidate passes the verification under any radius limit.
    """
    names = list(names or start)
    fixed = dict(fixed or {})
    radii: dict[tuple[float, ...], float] = {}
    costs: dict[tuple[float, ...], float] = {}
    verified: dict[tuple[float, ...], tuple[bool, list]] = {}
    recall = memo or (lambda what, key, compute: compute())
    where = {"model": model, "control_rate_hz": control_rate_hz, "progress": progress, "rig": rig}

    def gains_of(key) -> dict[str, float]:
        return {**fixed, **{n: float(10.0**v) for n, v in zip(names, key, strict=True)}}

    chord: dict = {}

    def radius_payload(key) -> dict:
        try:
            radius = max(corner_radii(lambda: factory(gains_of(key)), chord=chord, model=model, rig=rig))
        except ValueError:  # gain outside the controller's valid range
            return {"radius": math.inf}
        return {"radius": radius, **({"jacobian": chord["jacobian"]} if "jacobian" in chord else {})}

    def radius_of(key) -> float:
        if key not in radii:
            payload = recall("radius", key, lambda: radius_payload(key))
            if "jacobian" in payload:  # the next search starts from it, whether computed or stored
                chord["jacobian"] = payload["jacobian"]
            radii[key] = float(payload["radius"])
        return radii[key]

    def cost_payload(key) -> dict:
        try:
            cost = scenario_cost(lambda: factory(gains_of(key)), **where)
        except ValueError:  # gain outside the controller's valid range
            cost = math.inf
        return {"cost": cost if math.isfinite(cost) else 2.0e3}

    def cost_of(key) -> float:
        if key not in costs:
            costs[key] = float(recall("cost", key, lambda: cost_payload(key))["cost"])
        return costs[key]

    def verify_payload(key) -> dict:
        runs = corner_rollouts(lambda: factory(gains_of(key)), stop_at_divergence=True, references=_VERIFY, **where)
        bad = [f"{name} on {label}" for name, label, div, _ in runs if div]
        ok, verdict = (False, f"diverged: {bad[0]}") if bad else _spread_ok(runs)
        return {
            "ok": ok,
            "verdict": verdict,
            "references": np.array([r[0] for r in runs]),
            "corners": np.array([r[1] for r in runs]),
            "diverged": np.array([r[2] for r in runs], dtype=bool),
            "rms_mm": np.array([r[3] for r in runs], dtype=float),
        }

    rejected: set[tuple[float, ...]] = set()  # distinct candidates (a key can be re-ranked under a later limit)
    for limit in radius_limits:
        evaluated: set[tuple[float, ...]] = set()

        def objective(z: np.ndarray, limit=limit, evaluated=evaluated) -> float:
            key = tuple(np.round(z, 12))
            radius = radius_of(key)
            cost = cost_of(key) if radius < limit else 1.0e3 + (radius if math.isfinite(radius) else 1.0e3)
            if log and key not in evaluated:
                shown = ", ".join(f"{n}={gains_of(key)[n]:.4g}" for n in names)
                log(f"[limit {limit:.2f}] {shown}  worst radius {radius:.4f}  cost {cost:.5g} mm")
            evaluated.add(key)
            return cost

        z0 = np.log10([start[n] for n in names])
        minimize(objective, z0, method="Nelder-Mead", options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-5})
        ranked = sorted((costs[k], k) for k in evaluated if radii[k] < limit and costs.get(k, 2e3) < 1.0e3)
        for cost, key in ranked[:max_verifications]:
            if key not in verified:
                payload = recall("verify", key, lambda k=key: verify_payload(k))
                runs = [
                    (str(name), str(label), bool(div), float(rms))
                    for name, label, div, rms in zip(
                        np.atleast_1d(payload["references"]).tolist(),
                        np.atleast_1d(payload["corners"]).tolist(),
                        np.atleast_1d(payload["diverged"]).tolist(),
                        np.atleast_1d(payload["rms_mm"]).tolist(),
                        strict=True,
                    )
                ]
                verified[key] = (bool(payload["ok"]), runs)
                if log:
                    log(f"verify (limit {limit:.2f}): cost {cost:.5g} mm -> {payload['verdict']}")
            ok, runs = verified[key]
            if not ok:
                rejected.add(key)
                continue
            sine = [r[3] for r in runs if r[0] == "sine"]
            step = [r[3] for r in runs if r[0] == "step"]
            return TuningResult(
                gains=gains_of(key),
                cost_mm=cost,
                worst_radius=radii[key],
                radius_limit=limit,
                evaluations=len(radii),
                rejected=len(rejected),
                corner_median_rms_mm=float(np.median(sine)),
                corner_worst_rms_mm=float(np.max(sine)),
                step_corner_median_rms_mm=float(np.median(step)),
                step_corner_worst_rms_mm=float(np.max(step)),
                runs=tuple(runs),
            )
    raise RuntimeError(f"tune: no candidate passed the verification under radius limits {tuple(radius_limits)}")
