"""One gain-tuning procedure for every controller, so that comparisons are fair.

Procedure (used by ``scripts/design_100hz_preset.py`` for NDOBC and ``scripts/tune_pid.py``
for PID):

1. **Stable on every corner first.** A candidate's sampled-data spectral radius
   (:func:`pm_mujoco.stability.sampled_data_stability`) is computed on all 64 corners of the
   box where each Table 1 coefficient is independently +-10 %, at the operating points
   ``OPERATING_POINTS_M`` (2, 15 and 30 mm: the sine's range, where K(P) and B(P) differ); a
   candidate whose worst radius exceeds ``RADIUS_LIMIT`` (0.95, a margin below 1) is
   penalised out.
2. **Then best on the scenario.** Among those, minimise the worst sine-tracking RMS [mm]
   (``0.015 sin(3t) + 0.015`` m, 10 s, metrics over t >= 1 s, default friction) over the
   plant sets C, C1 and C2, with the controller's model set C.
3. Nelder-Mead (scipy) on the base-10 logarithm of the gains from a documented start,
   deterministic.
4. **Verified in the full nonlinear simulation.** The linear margin does not see large-signal
   events (with the pressure saturated above 263 kPa, K(P) < 0 and the plant itself runs away
   to an end stop). The evaluated candidates are taken in order of cost and each is rolled
   out on the sine, with friction, on all 64 corners; the first with no diverged corner and
   no corner far worse than the rest (worst corner RMS at most ``CORNER_SPREAD_LIMIT`` = 5
   times the median: a corner near a limit cycle) is the result.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from controllers import Controller

from .params import PlantConfig, corner_params, muscle_set
from .references import Sine
from .rollout import run_closed_loop
from .stability import sampled_data_stability

__all__ = [
    "CORNER_SPREAD_LIMIT",
    "OPERATING_POINTS_M",
    "RADIUS_LIMIT",
    "TuningResult",
    "corner_radii",
    "corner_rollouts",
    "scenario_cost",
    "tune",
]

#: Largest accepted spectral radius on any corner.
RADIUS_LIMIT = 0.95
#: Largest accepted ratio of the worst to the median corner RMS in the verification.
CORNER_SPREAD_LIMIT = 5.0
#: Constant references at which the loop is linearised [m].
OPERATING_POINTS_M = (0.002, 0.015, 0.030)
_SETS = ("C", "C1", "C2")


@dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune`.

    Attributes
    ----------
    gains : dict
    cost_mm : float
        Worst sine RMS over C, C1, C2 [mm].
    worst_radius : float
        Worst corner spectral radius.
    evaluations : int
        Nelder-Mead evaluations.
    rejected : int
        Better-cost candidates rejected because a corner rollout diverged.
    corner_median_rms_mm, corner_worst_rms_mm : float
        Sine RMS over the 64 corner rollouts with friction [mm].
    """

    gains: dict[str, float]
    cost_mm: float
    worst_radius: float
    evaluations: int
    rejected: int
    corner_median_rms_mm: float
    corner_worst_rms_mm: float

    def summary(self) -> str:
        """A few lines for the terminal: the gains and every number the choice rests on."""
        return (
            f"chosen: {self.gains}\n  worst sine RMS over C/C1/C2 {self.cost_mm:.5f} mm, worst corner radius "
            f"{self.worst_radius:.4f}, {self.evaluations} evaluations, {self.rejected} better candidates "
            f"rejected in verification\n  64-corner sine rollouts with friction: RMS median "
            f"{self.corner_median_rms_mm:.4f} mm, worst {self.corner_worst_rms_mm:.4f} mm"
        )


def corner_radii(make: Callable[[], Controller], config: PlantConfig | None = None) -> list[float]:
    """Worst spectral radius over ``OPERATING_POINTS_M`` on each of the 64 corners.

    Coulomb friction is excluded from the linearisation (see :mod:`pm_mujoco.stability`).
    """
    base = config or PlantConfig()
    radii = []
    for _label, params in corner_params():
        worst = 0.0
        for xr in OPERATING_POINTS_M:
            try:
                r = sampled_data_stability(
                    make(), base.replace(muscle=params), reference_m=xr
                ).spectral_radius
            except RuntimeError:  # no fixed point / saturated: count as unstable
                r = math.inf
            worst = max(worst, r)
        radii.append(worst)
    return radii


def scenario_cost(make: Callable[[], Controller], duration_s: float = 10.0) -> float:
    """Worst sine RMS [mm] over plant sets C, C1, C2 (inf if a run diverges)."""
    worst = 0.0
    for name in _SETS:
        traj = run_closed_loop(
            make(),
            Sine(),
            PlantConfig(muscle=muscle_set(name)),
            duration_s=duration_s,
            on_divergence="return",
        )
        if traj.diverged:
            return math.inf
        worst = max(worst, traj.metrics().rms_mm)
    return worst


def corner_rollouts(
    make: Callable[[], Controller], duration_s: float = 10.0, stop_at_divergence: bool = False
) -> list[tuple[str, bool, float]]:
    """Sine rollouts with friction on all 64 corners: (label, diverged, rms_mm).

    With ``stop_at_divergence`` the list ends at the first diverged corner.
    """
    out = []
    for label, params in corner_params():
        traj = run_closed_loop(
            make(), Sine(), PlantConfig(muscle=params), duration_s=duration_s, on_divergence="return"
        )
        out.append((label, traj.diverged, math.nan if traj.diverged else traj.metrics().rms_mm))
        if traj.diverged and stop_at_divergence:
            break
    return out


def tune(
    factory: Callable[[dict[str, float]], Controller],
    start: dict[str, float],
    *,
    max_evaluations: int = 120,
    log: Callable[[str], None] | None = None,
    fixed: dict[str, float] | None = None,
    names: Sequence[str] | None = None,
    max_verifications: int = 40,
) -> TuningResult:
    """Tune the gains ``names`` (default all of ``start``) by the module's procedure.

    Parameters
    ----------
    factory : callable
        ``factory(gains) -> Controller``, a fresh controller for a gain dict.
    start : dict
        Starting gains (all > 0).
    max_evaluations : int
        Nelder-Mead budget.
    log : callable, optional
        Receives one progress line per evaluation.
    fixed : dict, optional
        Gains held constant.
    max_verifications : int
        How many candidates (best cost first) may be verified by corner rollouts.
    """
    names = list(names or start)
    fixed = dict(fixed or {})
    cache: dict[tuple[float, ...], tuple[float, float]] = {}

    def gains_of(z: np.ndarray) -> dict[str, float]:
        return {**fixed, **{n: float(10.0**v) for n, v in zip(names, z, strict=True)}}

    def objective(z: np.ndarray) -> float:
        key = tuple(np.round(z, 12))
        if key not in cache:
            gains = gains_of(z)
            try:
                radius = max(corner_radii(lambda: factory(gains)))
            except ValueError:  # gain outside the controller's valid range
                radius = math.inf
            if radius >= RADIUS_LIMIT:
                cost = 1.0e3 + (radius if math.isfinite(radius) else 1.0e3)
            else:
                cost = scenario_cost(lambda: factory(gains))
                cost = cost if math.isfinite(cost) else 2.0e3
            cache[key] = (cost, radius)
            if log:
                shown = ", ".join(f"{n}={gains[n]:.4g}" for n in names)
                log(f"[{len(cache):3d}] {shown}  worst radius {radius:.4f}  cost {cost:.5g} mm")
        return cache[key][0]

    z0 = np.log10([start[n] for n in names])
    minimize(
        objective, z0, method="Nelder-Mead", options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-5}
    )
    ranked = sorted((v[0], k) for k, v in cache.items() if v[0] < 1.0e3)
    for rejected, (cost, key) in enumerate(ranked[:max_verifications]):
        gains = gains_of(np.array(key))
        runs = corner_rollouts(lambda g=gains: factory(g), stop_at_divergence=True)
        bad = [label for label, div, _ in runs if div]
        rms = sorted(r for _, _, r in runs)
        spread = rms[-1] / float(np.median(rms)) if not bad else math.inf
        if log:
            verdict = f"diverged on {bad[0]}" if bad else f"worst/median corner RMS {spread:.2f}"
            log(f"verify {rejected + 1}: cost {cost:.5g} mm -> {verdict}")
        if not bad and spread <= CORNER_SPREAD_LIMIT:
            return TuningResult(
                gains=gains,
                cost_mm=cost,
                worst_radius=cache[key][1],
                evaluations=len(cache),
                rejected=rejected,
                corner_median_rms_mm=float(np.median(rms)),
                corner_worst_rms_mm=rms[-1],
            )
    raise RuntimeError(f"tune: none of the {min(len(ranked), max_verifications)} best candidates passed")
