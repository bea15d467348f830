"""One gain-tuning procedure for every controller, so that comparisons are fair.

Procedure (run by ``pm-mujoco tune --method search``, :mod:`pm_mujoco.jobs.tune`; its measures,
steps 1, 2 and 4, are also those of the default design, :mod:`pm_mujoco.design.gain_design`;
for set C as written below, for another model about that model):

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
6. **Never empty-handed.** If no candidate passes under any limit, the result is the best
   effort (:attr:`TuningResult.meets_margin` False): of the verified candidates, the first in
   the procedure's order (radius limits in turn, lowest cost first within a limit) among those
   with no safety stop, else the first of all; with none verified (no candidate under any
   limit), the candidate of the smallest worst-corner radius. Its verification is run on all
   corners and references (no early stop), and :attr:`TuningResult.failures` lists what fails:
   corners whose radius is not below the first limit, runs that hit the safety stop, and runs
   above the spread rule's bound.

The box (step 1's and step 4's corners) is +-10 % per coefficient by default; ``box`` gives
another relative half-width per coefficient (:func:`~pm_mujoco.core.params.corner_params`).
The cost's plants (step 2) stay the model x1, x0.9, x1.1 whatever the box.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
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
    "DEFAULT_BOX",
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
    "verified_result",
    "verify_corners",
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
#: The box's relative half-width per coefficient when none is given (+-10 %).
DEFAULT_BOX = 0.1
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
    meets_margin : bool
        True: the result passed the verification under ``radius_limit``. False: no candidate
        did under any limit, and this is the best effort (module docstring, step 6).
    corner_radii : tuple of (str, float)
        (corner label, worst spectral radius over ``OPERATING_POINTS_M``) for every corner.
    failures : tuple of (str, str, float, float)
        What fails (empty when ``meets_margin``): ``("radius", corner, radius, limit)`` for
        a radius not below the first limit; ``(reference, corner, nan, nan)`` with the RMS
        ``nan`` for a run that hit the safety stop; ``(reference, corner, rms_mm, bound_mm)``
        for a run above the spread rule's bound.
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
    meets_margin: bool = True
    corner_radii: tuple[tuple[str, float], ...] = ()
    failures: tuple[tuple[str, str, float, float], ...] = ()

    @property
    def verdict(self) -> str:
        """``"meets the margin"`` or ``"best effort"``."""
        return "meets the margin" if self.meets_margin else "best effort"

    def summary(self) -> str:
        """A few lines for the terminal: the gains and every number the choice rests on."""
        head = "" if self.meets_margin else f"best effort ({len(self.failures)} failing checks): "
        limit = f"limit {self.radius_limit:.2f}" if math.isfinite(self.radius_limit) else "under no limit"
        return (
            f"{head}chosen: {self.gains}\n  worst sine RMS over the model x1/x0.9/x1.1 (C/C1/C2 for set C) "
            f"{self.cost_mm:.5f} mm, worst corner radius "
            f"{self.worst_radius:.4f} ({limit}), {self.evaluations} evaluations, "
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
    box: float | Mapping[str, float] | None = None,
) -> list[float]:
    """Worst spectral radius over ``OPERATING_POINTS_M`` on each of the 64 corners.

    The corners are those of the box about ``model`` (default set C) whose relative
    half-width per coefficient is ``box`` (:func:`~pm_mujoco.core.params.corner_params`'s
    ``spread``; default :data:`DEFAULT_BOX`, +-10 %).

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
    plants = [base.replace(muscle=params) for _label, params in corner_params(model, _box(box))]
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


def _box(box):
    return DEFAULT_BOX if box is None else box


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
    box: float | Mapping[str, float] | None = None,
) -> list[tuple[str, str, bool, float]]:
    """Rollouts with friction on all 64 corners: (reference name, corner, diverged, rms_mm).

    The corners are those of the box ``box`` about ``model`` (default set C; the box as
    :func:`corner_radii`'s, default +-10 %). Every reference
    and corner runs as a lane of one batch. With ``stop_at_divergence`` the batch ends as soon
    as a run fails, and the list holds only the failed run(s). ``progress`` is called after
    every control period. The runs are on ``rig`` (default the ideal loop), with ``config``'s
    friction and supply (default ``PlantConfig()``).
    """
    corners = list(corner_params(model, _box(box)))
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


def _failures(
    corner_radii: Sequence[tuple[str, float]], runs: Sequence[tuple[str, str, bool, float]], limit: float
) -> tuple[tuple[str, str, float, float], ...]:
    """What a candidate fails (:attr:`TuningResult.failures`): radius, safety stop, spread."""
    out = [("radius", label, radius, limit) for label, radius in corner_radii if not radius < limit]
    for name in dict.fromkeys(r[0] for r in runs):
        mine = [r for r in runs if r[0] == name]
        finite = [r[3] for r in mine if not r[2] and math.isfinite(r[3])]
        bound = CORNER_SPREAD_LIMIT * float(np.median(finite)) + CORNER_RMS_FLOOR_MM if finite else math.nan
        for _name, label, diverged, rms in mine:
            if diverged or not math.isfinite(rms):
                out.append((name, label, math.nan, math.nan))
            elif rms > bound:
                out.append((name, label, rms, bound))
    return tuple(out)


def verify_corners(
    make: Callable[[], Controller], *, stop_at_divergence: bool = True, step_first: bool = False, **where
) -> tuple[bool, str, list[tuple[str, str, bool, float]]]:
    """The procedure's verification of one controller (step 4): :func:`corner_rollouts` of the sine
    and the 15 mm step (``where``: its ``model``, ``control_rate_hz``, ``rig``, ``box``); passed when
    no run diverges and the spread rule holds for each reference. Returns ``(passed, verdict, runs)``;
    the verdict of a divergence names every run.

    With ``stop_at_divergence`` the references run one after the other, the sine first (the step
    first with ``step_first``), and the first that fails ends the verification: its batch at the
    first divergence, or, when the spread rule fails, before the next reference, which could not
    make the controller pass. ``runs`` then holds what was run. Each rollout is a lane of its own,
    and ``runs`` and the verdict list the sine before the step whatever ran first, so a
    verification that passes gives the same runs and verdict, to the bit, as one batch of both
    references. Without ``stop_at_divergence`` both references run to the end in one batch (a best
    effort's report lists every failure)."""
    order = _VERIFY[::-1] if step_first else _VERIFY
    batches = [_VERIFY] if not stop_at_divergence else [(reference,) for reference in order]
    names = [reference.name for reference in _VERIFY]
    runs: list[tuple[str, str, bool, float]] = []
    for references in batches:
        part = corner_rollouts(make, stop_at_divergence=stop_at_divergence, references=references, **where)
        runs = sorted(runs + part, key=lambda run: names.index(run[0]))  # stable: corner order kept
        bad = [f"{name} on {label}" for name, label, diverged, _ in runs if diverged]
        if bad:
            return False, f"diverged: {', '.join(bad)}", runs
        passed, verdict = _spread_ok(runs)
        if not passed:
            return False, verdict, runs
    return True, verdict, runs


def verified_result(
    gains: Mapping[str, float],
    *,
    cost_mm: float,
    worst_radius: float,
    radius_limit: float,
    evaluations: int,
    rejected: int,
    runs: Sequence[tuple[str, str, bool, float]],
    meets_margin: bool,
    corner_radii: Sequence[tuple[str, float]],
    failure_limit: float,
) -> TuningResult:
    """A :class:`TuningResult` from a candidate's verification ``runs`` (:func:`corner_rollouts`' rows):
    the sine's and the step's corner median and worst RMS, and, unless ``meets_margin``, the
    failures (:func:`_failures`, the radius against ``failure_limit``). The median is over the runs
    that did not stop (a best effort's may have); the worst is nan then."""
    sine = [r[3] for r in runs if r[0] == "sine"] or [math.nan]
    step = [r[3] for r in runs if r[0] == "step"] or [math.nan]

    def median(values):
        finite = [v for v in values if math.isfinite(v)]
        return float(np.median(finite)) if finite else math.nan

    return TuningResult(
        gains=dict(gains),
        cost_mm=cost_mm,
        worst_radius=worst_radius,
        radius_limit=radius_limit,
        evaluations=evaluations,
        rejected=rejected,
        corner_median_rms_mm=median(sine),
        corner_worst_rms_mm=float(np.max(sine)),
        step_corner_median_rms_mm=median(step),
        step_corner_worst_rms_mm=float(np.max(step)),
        runs=tuple(runs),
        meets_margin=meets_margin,
        corner_radii=corner_radii,
        failures=() if meets_margin else _failures(corner_radii, runs, failure_limit),
    )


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
    box: float | Mapping[str, float] | None = None,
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
        The muscle tuned for (default set C): the corners are the box about it and the
        cost's plants are :func:`cost_plants` of it.
    control_rate_hz : float
        Control rate of the rollouts [Hz] (the radii use the controller's ``dt_s``).
    memo : callable, optional
        ``memo(what, key, compute) -> dict``: every radius, cost and verification goes
        through it, in the order the search needs them (``what`` is ``"radius"``, ``"cost"``,
        ``"verify"`` or, for a best effort's full verification, ``"verify-all"``; ``key`` the
        candidate's log-gains, ``compute()`` the payload). A checkpoint returns a stored
        payload instead of computing it (:mod:`pm_mujoco.jobs.tune`); the search is
        deterministic, so the result is the same to the bit.
    progress : callable, optional
        Called with ``1`` after every control period of the rollouts (it may raise to
        abandon the search, e.g. on a stop request).
    rig : Rig, optional
        Tune for this rig profile: every step (radii, cost, verification) runs on it.
    box : float or mapping of str to float, optional
        The relative half-width of the corners' box, one or per coefficient (default
        :data:`DEFAULT_BOX`, +-10 %).

    Returns
    -------
    TuningResult
        The first candidate that passes; if none does under any limit, the best effort
        (``meets_margin`` False, module docstring step 6).
    """
    names = list(names or start)
    fixed = dict(fixed or {})
    box = _box(box)
    radii: dict[tuple[float, ...], float] = {}
    corner_radii_of: dict[tuple[float, ...], tuple[tuple[str, float], ...]] = {}
    costs: dict[tuple[float, ...], float] = {}
    verified: dict[tuple[float, ...], tuple[bool, list]] = {}
    recall = memo or (lambda what, key, compute: compute())
    where = {"model": model, "control_rate_hz": control_rate_hz, "progress": progress, "rig": rig}
    labels = [label for label, _params in corner_params(model, box)]

    def gains_of(key) -> dict[str, float]:
        return {**fixed, **{n: float(10.0**v) for n, v in zip(names, key, strict=True)}}

    chord: dict = {}

    def radius_payload(key) -> dict:
        try:
            per_corner = corner_radii(lambda: factory(gains_of(key)), chord=chord, model=model, rig=rig, box=box)
        except ValueError:  # gain outside the controller's valid range
            return {"radius": math.inf}
        return {
            "radius": max(per_corner),
            "corner_radii": np.asarray(per_corner, dtype=float),
            **({"jacobian": chord["jacobian"]} if "jacobian" in chord else {}),
        }

    def radius_of(key) -> float:
        if key not in radii:
            payload = recall("radius", key, lambda: radius_payload(key))
            if "jacobian" in payload:  # the next search starts from it, whether computed or stored
                chord["jacobian"] = payload["jacobian"]
            radii[key] = float(payload["radius"])
            per_corner = np.atleast_1d(payload.get("corner_radii", np.full(len(labels), math.inf))).tolist()
            if len(per_corner) != len(labels):  # a stand-in radius without corners (tests)
                per_corner = [radii[key]] * len(labels)
            corner_radii_of[key] = tuple((label, float(r)) for label, r in zip(labels, per_corner, strict=True))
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

    def verify_payload(key, stop_at_divergence: bool = True) -> dict:
        ok, verdict, runs = verify_corners(
            lambda: factory(gains_of(key)), stop_at_divergence=stop_at_divergence, box=box, **where
        )
        return {
            "ok": ok,
            "verdict": verdict,
            "references": np.array([r[0] for r in runs]),
            "corners": np.array([r[1] for r in runs]),
            "diverged": np.array([r[2] for r in runs], dtype=bool),
            "rms_mm": np.array([r[3] for r in runs], dtype=float),
        }

    def runs_of(payload) -> list[tuple[str, str, bool, float]]:
        return [
            (str(name), str(label), bool(div), float(rms))
            for name, label, div, rms in zip(
                np.atleast_1d(payload["references"]).tolist(),
                np.atleast_1d(payload["corners"]).tolist(),
                np.atleast_1d(payload["diverged"]).tolist(),
                np.atleast_1d(payload["rms_mm"]).tolist(),
                strict=True,
            )
        ]

    def result_of(key, limit: float, runs, meets: bool) -> TuningResult:
        return verified_result(
            gains_of(key),
            cost_mm=costs[key],
            worst_radius=radii[key],
            radius_limit=limit,
            evaluations=len(radii),
            rejected=len(rejected),
            runs=runs,
            meets_margin=meets,
            corner_radii=corner_radii_of[key],
            failure_limit=radius_limits[0],
        )

    rejected: set[tuple[float, ...]] = set()  # distinct candidates (a key can be re-ranked under a later limit)
    order: list[tuple[float, tuple[float, ...]]] = []  # (limit, key): the verified candidates, in the procedure's order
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
                verified[key] = (bool(payload["ok"]), runs_of(payload))
                order.append((limit, key))
                if log:
                    log(f"verify (limit {limit:.2f}): cost {cost:.5g} mm -> {payload['verdict']}")
            ok, runs = verified[key]
            if not ok:
                rejected.add(key)
                continue
            return result_of(key, limit, runs, True)

    # best effort (module docstring, step 6)
    if order:
        safe = [(limit, key) for limit, key in order if not any(r[2] for r in verified[key][1])]
        limit, key = (safe or order)[0]
    else:
        finite = [k for k in radii if math.isfinite(radii[k])] or list(radii)
        key = min(finite, key=lambda k: (radii[k], costs.get(k, math.inf)))
        limit = math.nan
    cost_of(key)
    if key in verified and not any(r[2] for r in verified[key][1]):
        runs = verified[key][1]  # not stopped early: every run is there
    else:
        payload = recall("verify-all", key, lambda: verify_payload(key, stop_at_divergence=False))
        runs = runs_of(payload)
    result = result_of(key, limit, runs, False)
    if log:
        log(
            f"best effort: no candidate passed under radius limits {tuple(radius_limits)}; "
            f"{len(result.failures)} checks fail"
        )
    return result
