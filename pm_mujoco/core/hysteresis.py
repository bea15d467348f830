"""A rate-independent hysteresis of the muscle force (Prandtl-Ishlinskii play operators), no MuJoCo import.

A McKibben muscle pulls less while it is being inflated than while it is being deflated at
the same pressure and length (friction between the braid's threads and the bladder); the
pressure-length curve is a loop. This module adds that loop as a force ``h`` [N] to the
muscle force, driven by the gauge pressure ``P`` [Pa] through ``N`` play (backlash)
operators of radii ``r_i`` [Pa]::

    y_i <- clip(y_i, P - r_i, P + r_i)                     (per step, after P is known)
    h = (W / 2) * (1/N) * sum_i (y_i - P) / r_i             in [-W/2, +W/2]

The radii are evenly spaced, ``r_i = (i / N) * transition_pa / 2`` for ``i = 1..N``. While the
pressure rises far enough every operator lags by its radius, ``y_i - P = -r_i``, and
``h = -W/2``; while it falls, ``h = +W/2``. After a reversal ``h`` moves from one branch to
the other, piecewise linearly, over a pressure change of ``transition_pa``.

Loop width
----------
``width_n = W`` is the force width of the loop: on a slow pressure triangle whose
amplitude exceeds ``transition_pa``, the rising and the falling branch differ by ``W`` at
every pressure at least ``transition_pa`` past the last reversal. In the quasi-static
pressure-length loop of the seed's model, ``K(P)*x = F(P) - M*g + h``, the two branches are
``W / K(P)`` apart in contraction; :func:`width_for_stroke_fraction` converts a loop width
given as a fraction of a stroke at one stiffness into ``W``. The default ``W = 12 N`` is a
4.3 mm loop, 14 % of a 30 mm stroke, at set C's stiffness ``K = 2.82 kN/m`` at the pressure
that holds 15 mm (214 kPa); small McKibben muscles are reported with loops of 10-20 % of
the stroke.

The model is rate-independent (only the order of the pressure values matters, not their
timing) and has the wiping-out property: once the pressure passes the extremum where a
minor loop began, the operators are exactly where they would be had the minor loop never
happened. The state is a tuple of ``N`` values (floats for one lane, arrays for N lanes);
every function is arithmetic that runs unchanged on both.
"""

from __future__ import annotations

from dataclasses import dataclass

from pm_mujoco.core.arrays import clip
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import check_range

__all__ = [
    "HysteresisParams",
    "hysteresis_force_n",
    "initial_state",
    "radii_pa",
    "update_state",
    "width_for_stroke_fraction",
]


@dataclass(frozen=True)
class HysteresisParams:
    """The play-operator hysteresis of the module docstring.

    Attributes
    ----------
    width_n : float
        Force width ``W`` of the loop [N], in [0, 1000]; 0 disables it. Default 12 N.
    transition_pa : float
        Pressure change after a reversal over which the force moves fully to the other
        branch [Pa], in (0, 1e6]. Default 100 kPa.
    elements : int
        Number of play operators ``N``, in [1, 64]. Default 4.
    """

    width_n: float = 12.0
    transition_pa: float = 1.0e5
    elements: int = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "width_n", check_range("width_n", self.width_n, 0.0, 1000.0, unit="N"))
        transition = check_range("transition_pa", self.transition_pa, 0.0, 1.0e6, low_open=True, unit="Pa")
        object.__setattr__(self, "transition_pa", transition)
        if isinstance(self.elements, bool) or not isinstance(self.elements, int) or not 1 <= self.elements <= 64:
            raise ParameterError("elements", f"must be an int in [1, 64], got {self.elements!r}")


def radii_pa(params: HysteresisParams) -> tuple[float, ...]:
    """The play operators' radii ``r_i = (i/N) * transition_pa/2`` [Pa], ``i = 1..N``."""
    n = params.elements
    return tuple(0.5 * params.transition_pa * (i / n) for i in range(1, n + 1))


def initial_state(params: HysteresisParams, pressure_pa) -> tuple:
    """A relaxed state at the gauge pressure ``pressure_pa`` [Pa]: every ``y_i = P``, so ``h = 0``.

    ``pressure_pa`` may be an array (one value per lane); the state then holds arrays.
    """
    return tuple(pressure_pa + 0.0 * r for r in radii_pa(params))


def update_state(params: HysteresisParams, state: tuple, pressure_pa) -> tuple:
    """Advance the play operators to the gauge pressure ``pressure_pa`` [Pa]; returns the new state."""
    return tuple(clip(y, pressure_pa - r, pressure_pa + r) for y, r in zip(state, radii_pa(params), strict=True))


def hysteresis_force_n(params: HysteresisParams, state: tuple, pressure_pa):
    """The hysteretic force ``h`` [N] (positive up, added to the muscle force) at ``pressure_pa`` [Pa].

    ``state`` must already be updated to ``pressure_pa`` (:func:`update_state`); then
    ``h`` is in [-W/2, +W/2].
    """
    radii = radii_pa(params)
    total = 0.0
    for y, r in zip(state, radii, strict=True):
        total = total + (y - pressure_pa) / r
    return (0.5 * params.width_n / len(radii)) * total


def width_for_stroke_fraction(fraction: float, stroke_m: float, stiffness_n_per_m: float) -> float:
    """The force width [N] whose quasi-static loop is ``fraction * stroke_m`` wide at ``stiffness_n_per_m``.

    Parameters
    ----------
    fraction : float
        Loop width as a fraction of the stroke, in [0, 1].
    stroke_m : float
        Stroke [m], in (0, 1].
    stiffness_n_per_m : float
        The muscle's stiffness ``K(P)`` at the pressure of interest [N/m], in (0, 1e7].
    """
    f = check_range("fraction", fraction, 0.0, 1.0)
    s = check_range("stroke_m", stroke_m, 0.0, 1.0, low_open=True, unit="m")
    k = check_range("stiffness_n_per_m", stiffness_n_per_m, 0.0, 1.0e7, low_open=True, unit="N/m")
    return f * s * k
