"""Pneumatic-muscle coefficients (seed Table 1) and plant settings, in SI units.

The seed paper's model (eq. 1-5) of a pneumatic muscle (PM) lifting a mass ``M``::

    M*xdd + B(P)*xd + K(P)*x = F(P) - M*g
    K(P) = K0 + K1*P,   F(P) = F0 + F1*P
    B(P) = B0i + B1i*P  (inflating),   B0d + B1d*P  (deflating)

``x`` [m] is the contraction (positive up, 0 = fully deflated), ``P`` [Pa] the gauge
pressure. Table 1 of the seed gives the evaluation set ``C`` and ``C1 = 0.9*C``,
``C2 = 1.1*C``; the seed lists a single damping set, used here for inflation and
deflation alike unless a deflation set is given explicitly.

Everything that describes the *plant* but is not one of the seed's coefficients
(friction, supply limits, valve lag, physics step) lives in :class:`PlantConfig`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.force_law import holding_pressure

__all__ = [
    "COEFFICIENT_NAMES",
    "GRAVITY_M_PER_S2",
    "MASS_KG",
    "SLIDER_RANGE_M",
    "TABLE1_C",
    "MuscleParams",
    "PlantConfig",
    "check_finite",
    "check_range",
    "check_seed",
    "corner_params",
    "muscle_set",
    "seeded_muscle",
]

#: Load mass of the seed [kg].
MASS_KG = 0.829
#: Gravitational acceleration [m/s^2].
GRAVITY_M_PER_S2 = 9.81
#: Mechanical end stops of the slider [m]: -10 mm (muscle stretched past its deflated
#: length) to +50 mm contraction (about 25 % of a 200 mm muscle). The MJCF joint range.
SLIDER_RANGE_M = (-0.010, 0.050)

#: The six Table 1 coefficients, in the order the seed lists them.
COEFFICIENT_NAMES = ("F0", "F1", "K0", "K1", "B0", "B1")

#: Table 1, evaluation set C, in SI units.
#: F0 [N], F1 [N/Pa], K0 [N/m], K1 [N/(m*Pa)], B0 [N*s/m], B1 [N*s/(m*Pa)].
TABLE1_C = {
    "F0": -103.36,
    "F1": 7.1975e-4,
    "K0": 1.5010e4,
    "K1": -5.703e-2,
    "B0": 52.08,
    "B1": -1.245e-4,
}

_SET_SCALES = {"C": 1.0, "C1": 0.9, "C2": 1.1}


def check_finite(name: str, value: float) -> float:
    """Return ``value`` as a float, raising ``ValueError`` naming ``name`` if not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(name, f"must be finite, got {v!r}")
    return v


def check_range(
    name: str,
    value: float,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> float:
    """Validate that ``value`` is finite and inside ``[low, high]``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : float
        The value to check.
    low, high : float
        Bounds; ``-inf``/``inf`` for none.
    low_open, high_open : bool
        Exclude the bound itself.
    unit : str
        Unit appended to the message, e.g. ``"s"``.

    Returns
    -------
    float
        ``value`` converted to float.

    Raises
    ------
    ValueError
        ``"Parameter `dt`: must be in (0, inf) s, got -1.0"``.
    """
    v = check_finite(name, value)
    too_low = v <= low if low_open else v < low
    too_high = v >= high if high_open else v > high
    if too_low or too_high:
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        u = f" {unit}" if unit else ""
        raise ParameterError(name, f"must be in {lb}{low:g}, {high:g}{hb}{u}, got {v!r}")
    return v


def check_seed(name: str, value, *, allow_none: bool = True, allow_generator: bool = True):
    """Validate a random seed: an int (not bool) in [0, 2**32 - 1], ``None`` or a ``numpy.random.RandomState``.

    ``allow_generator`` admits a ``RandomState`` (what dm_control's tasks draw from). A
    ``numpy.random.Generator`` is refused with its own message: dm_control would pass it to
    ``RandomState(...)``, which cannot take one. Returns the value unchanged; raises
    ``ValueError`` naming ``name`` otherwise.
    """
    import numpy as np  # local: params has no hard numpy dependency otherwise

    if value is None and allow_none:
        return None
    if allow_generator and isinstance(value, np.random.RandomState):
        return value
    if isinstance(value, np.random.Generator):
        raise ParameterError(
            name,
            "a numpy.random.Generator is not accepted (dm_control draws from a "
            "numpy.random.RandomState); pass an int in [0, 2**32 - 1]"
            + (" or a RandomState" if allow_generator else "")
            + f", got {value!r}",
        )
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= int(value) <= 2**32 - 1:
        raise ParameterError(name, f"must be an int in [0, 2**32 - 1], got {value!r}")
    return int(value)


@dataclass(frozen=True)
class MuscleParams:
    """Coefficients of the seed's PM model (eq. 1-5), SI units.

    Attributes
    ----------
    F0 : float
        Force offset [N].
    F1 : float
        Force per pressure [N/Pa], > 0.
    K0 : float
        Stiffness offset [N/m], > 0.
    K1 : float
        Stiffness per pressure [N/(m*Pa)].
    B0 : float
        Damping offset while inflating [N*s/m], > 0.
    B1 : float
        Damping per pressure while inflating [N*s/(m*Pa)].
    B0d, B1d : float or None
        Damping while deflating; ``None`` (default, as in the seed) means equal to
        ``B0``/``B1``.
    mass_kg : float
        Moving mass [kg], in (0, 100].
    gravity_m_per_s2 : float
        Gravitational acceleration [m/s^2], in [0, 100].
    """

    F0: float = TABLE1_C["F0"]
    F1: float = TABLE1_C["F1"]
    K0: float = TABLE1_C["K0"]
    K1: float = TABLE1_C["K1"]
    B0: float = TABLE1_C["B0"]
    B1: float = TABLE1_C["B1"]
    B0d: float | None = None
    B1d: float | None = None
    mass_kg: float = MASS_KG
    gravity_m_per_s2: float = GRAVITY_M_PER_S2

    def __post_init__(self) -> None:
        for name in ("F0", "K1", "B1"):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))
        for name in ("F1", "K0", "B0"):
            object.__setattr__(self, name, check_range(name, getattr(self, name), 0.0, low_open=True))
        if self.B0d is not None:
            object.__setattr__(self, "B0d", check_range("B0d", self.B0d, 0.0, low_open=True))
        if self.B1d is not None:
            object.__setattr__(self, "B1d", check_finite("B1d", self.B1d))
        object.__setattr__(self, "mass_kg", check_range("mass_kg", self.mass_kg, 0.0, 100.0, low_open=True, unit="kg"))
        object.__setattr__(
            self,
            "gravity_m_per_s2",
            check_range("gravity_m_per_s2", self.gravity_m_per_s2, 0.0, 100.0, unit="m/s^2"),
        )

    # -- derived values --------------------------------------------------------------
    @property
    def deflation_B0(self) -> float:
        """Damping offset used while deflating [N*s/m]."""
        return self.B0 if self.B0d is None else self.B0d

    @property
    def deflation_B1(self) -> float:
        """Damping per pressure used while deflating [N*s/(m*Pa)]."""
        return self.B1 if self.B1d is None else self.B1d

    @property
    def symmetric_damping(self) -> bool:
        """True when inflation and deflation use the same damping coefficients."""
        return self.deflation_B0 == self.B0 and self.deflation_B1 == self.B1

    @property
    def weight_n(self) -> float:
        """Weight of the load, ``M*g`` [N]."""
        return self.mass_kg * self.gravity_m_per_s2

    def holding_pressure_pa(self, x_m: float) -> float:
        """Static pressure that holds the mass at contraction ``x_m`` [Pa] (no friction).

        Solves ``F(P) - K(P)*x = M*g`` for ``P`` (:func:`pm_mujoco.core.force_law.holding_pressure`).
        """
        x = check_finite("x_m", x_m)
        p = holding_pressure(self, x)
        if math.isnan(p):
            raise ParameterError("x_m", f"no holding pressure exists at {x!r} m")
        return p

    def coefficients(self) -> dict[str, float]:
        """The six Table 1 coefficients as a dict (inflation damping)."""
        return {name: getattr(self, name) for name in COEFFICIENT_NAMES}

    def scaled(self, **scales: float) -> MuscleParams:
        """Return a copy with coefficients multiplied by per-coefficient factors.

        Parameters
        ----------
        **scales : float
            Factors keyed by coefficient (``F0``, ``F1``, ``K0``, ``K1``, ``B0``, ``B1``),
            or by group (``F`` scales F0 and F1, ``K`` scales K0 and K1, ``B`` scales both
            damping pairs). Each factor must be in (0, 10]. ``B0``/``B1`` also scale the
            deflation set when one is given.

        Examples
        --------
        >>> MuscleParams().scaled(F=1.1, K=0.9).F1  # doctest: +ELLIPSIS
        0.000791...
        """
        factors = {name: 1.0 for name in COEFFICIENT_NAMES}
        groups = {"F": ("F0", "F1"), "K": ("K0", "K1"), "B": ("B0", "B1")}
        for key, value in scales.items():
            v = check_range(f"scale {key}", value, 0.0, 10.0, low_open=True)
            if key in groups:
                for name in groups[key]:
                    factors[name] *= v
            elif key in factors:
                factors[key] *= v
            else:
                allowed = ", ".join((*COEFFICIENT_NAMES, *groups))
                raise ParameterError(key, f"unknown coefficient; expected one of {allowed}")
        changes = {name: getattr(self, name) * factors[name] for name in COEFFICIENT_NAMES}
        if self.B0d is not None:
            changes["B0d"] = self.B0d * factors["B0"]
        if self.B1d is not None:
            changes["B1d"] = self.B1d * factors["B1"]
        return dataclasses.replace(self, **changes)


def muscle_set(name: str = "C") -> MuscleParams:
    """Return one of the seed's Table 1 sets: ``"C"``, ``"C1"`` (0.9*C) or ``"C2"`` (1.1*C)."""
    if name not in _SET_SCALES:
        raise ParameterError("name", f"must be one of C, C1, C2, got {name!r}")
    s = _SET_SCALES[name]
    return MuscleParams().scaled(**{c: s for c in COEFFICIENT_NAMES})


def seeded_muscle(seed: int, spread: float = 0.2) -> MuscleParams:
    """A muscle off set C: each coefficient independently set C's times a factor uniform in
    ``[1 - spread, 1 + spread]`` (``numpy.random.default_rng(seed)``, in ``COEFFICIENT_NAMES``
    order); the same seed gives the same muscle. For tests and benchmarks of the tuning.

    Raises
    ------
    ValueError
        ``seed`` not a non-negative integer, or ``spread`` not in [0, 0.5].
    """
    import numpy as np

    seed = check_seed("seed", seed, allow_none=False, allow_generator=False)
    spread = check_range("spread", spread, 0.0, 0.5)
    factors = np.random.default_rng(seed).uniform(1.0 - spread, 1.0 + spread, len(COEFFICIENT_NAMES))
    return muscle_set("C").scaled(**{c: float(f) for c, f in zip(COEFFICIENT_NAMES, factors, strict=True)})


def corner_params(
    base: MuscleParams | None = None, spread: float | Mapping[str, float] = 0.1
) -> list[tuple[str, MuscleParams]]:
    """All 64 corners of the box where each coefficient is independently ``1 +- spread``.

    Parameters
    ----------
    base : MuscleParams, optional
        The centre of the box (default set C).
    spread : float or mapping of str to float
        The relative half-width of the box, each in (0, 1): one for every coefficient, or one
        per coefficient (a mapping with exactly the keys of ``COEFFICIENT_NAMES``, e.g. the
        box ``pm-mujoco tune`` takes from an identification's confidence intervals).

    Returns
    -------
    list of (str, MuscleParams)
        A label such as ``"F0+ F1- K0+ K1+ B0- B1-"`` and the parameters, in a fixed order.
    """
    base = base or MuscleParams()
    if isinstance(spread, Mapping):
        if set(spread) != set(COEFFICIENT_NAMES):
            raise ParameterError(
                "spread", f"must have exactly the keys {', '.join(COEFFICIENT_NAMES)}, got {', '.join(spread)}"
            )
        spreads = {
            n: check_range("spread", spread[n], 0.0, 1.0, low_open=True, high_open=True) for n in COEFFICIENT_NAMES
        }
    else:
        check_range("spread", spread, 0.0, 1.0, low_open=True, high_open=True)
        spreads = dict.fromkeys(COEFFICIENT_NAMES, spread)
    out = []
    for index in range(2 ** len(COEFFICIENT_NAMES)):
        signs = [(index >> bit) & 1 for bit in range(len(COEFFICIENT_NAMES))]
        scales = {n: (1 + spreads[n] if s else 1 - spreads[n]) for n, s in zip(COEFFICIENT_NAMES, signs, strict=True)}
        label = " ".join(f"{n}{'+' if s else '-'}" for n, s in zip(COEFFICIENT_NAMES, signs, strict=True))
        out.append((label, base.scaled(**scales)))
    return out


@dataclass(frozen=True)
class PlantConfig:
    """Everything about the simulated rig that is not a Table 1 coefficient.

    Attributes
    ----------
    muscle : MuscleParams
        The plant's true coefficients (default: set C).
    coulomb_friction_n : float
        Coulomb friction level [N] (joint ``frictionloss``), in [0, 100]. Default 2 N.
    viscous_friction_ns_per_m : float
        Viscous friction [N*s/m] (joint ``damping``), in [0, 1000]. Default 5 N*s/m.
    pressure_min_pa, pressure_max_pa : float
        Supply limits on the applied gauge pressure [Pa]; default 0..600 kPa (6 bar valve).
    valve_time_constant_s : float
        First-order valve/chamber lag [s], in [0, 10]; 0 (default, as in the seed) means the
        pressure follows the command instantly. With ``integrator="RK4"`` a nonzero lag must
        be >= ``timestep_s/2`` (RK4 integrating a faster lag is unstable).
    tension_only : bool
        If True the muscle can only pull (force clipped at >= 0 N). Default False: the
        seed's eq. 1 has no such clip and in its working band the force is positive anyway.
    timestep_s : float
        Physics step [s], in (0, 0.01]. Default 1 ms.
    integrator : str
        MuJoCo integrator: ``"RK4"`` (default; the only one accurate enough here),
        ``"Euler"``, ``"implicit"`` or ``"implicitfast"``.
    """

    muscle: MuscleParams = field(default_factory=MuscleParams)
    coulomb_friction_n: float = 2.0
    viscous_friction_ns_per_m: float = 5.0
    pressure_min_pa: float = 0.0
    pressure_max_pa: float = 6.0e5
    valve_time_constant_s: float = 0.0
    tension_only: bool = False
    timestep_s: float = 1.0e-3
    integrator: str = "RK4"

    def __post_init__(self) -> None:
        if not isinstance(self.muscle, MuscleParams):
            raise ParameterError("muscle", f"must be a MuscleParams, got {type(self.muscle).__name__}")
        object.__setattr__(
            self,
            "coulomb_friction_n",
            check_range("coulomb_friction_n", self.coulomb_friction_n, 0, 100, unit="N"),
        )
        object.__setattr__(
            self,
            "viscous_friction_ns_per_m",
            check_range("viscous_friction_ns_per_m", self.viscous_friction_ns_per_m, 0, 1000, unit="N*s/m"),
        )
        pmin = check_range("pressure_min_pa", self.pressure_min_pa, 0.0, 1.0e7, unit="Pa")
        pmax = check_range("pressure_max_pa", self.pressure_max_pa, 0.0, 1.0e7, unit="Pa")
        if pmax <= pmin:
            raise ParameterError("pressure_max_pa", f"must be > pressure_min_pa ({pmin:g} Pa), got {pmax!r}")
        object.__setattr__(self, "pressure_min_pa", pmin)
        object.__setattr__(self, "pressure_max_pa", pmax)
        object.__setattr__(
            self,
            "valve_time_constant_s",
            check_range("valve_time_constant_s", self.valve_time_constant_s, 0.0, 10.0, unit="s"),
        )
        object.__setattr__(
            self, "timestep_s", check_range("timestep_s", self.timestep_s, 0.0, 0.01, low_open=True, unit="s")
        )
        if self.integrator not in ("RK4", "Euler", "implicit", "implicitfast"):
            raise ParameterError(
                "integrator", f"must be one of RK4, Euler, implicit, implicitfast, got {self.integrator!r}"
            )
        if not isinstance(self.tension_only, bool):
            raise ParameterError("tension_only", f"must be a bool, got {self.tension_only!r}")
        tau = self.valve_time_constant_s
        if self.integrator == "RK4" and 0.0 < tau < 0.5 * self.timestep_s:
            # RK4 integrates the lag act' = (ctrl - act)/tau; it is unstable for timestep/tau > 2.785
            # (the mass is thrown off at once), so require timestep/tau <= 2.
            raise ParameterError(
                "valve_time_constant_s",
                f"with integrator RK4 must be 0 (no lag) or >= "
                f"timestep_s/2 = {0.5 * self.timestep_s:g} s (faster lags make RK4 unstable), got {tau!r}",
            )

    def replace(self, **changes) -> PlantConfig:
        """Return a validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)
