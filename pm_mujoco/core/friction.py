"""The friction of the controller's model: Coulomb with a smooth sign of the reference velocity, and viscous.

The plant's slider has Coulomb friction ``Fc`` [N] (true stick, ideal Coulomb sliding) and viscous
friction ``c`` [N*s/m] (:class:`~pm_mujoco.core.params.PlantConfig`). A controller that knows them
puts the force that friction takes along the *reference* into its model::

    f_fric(xrd) = Fc*tanh(xrd/v_s) + c*xrd                                  [N]

``v_s`` [m/s] is the width of the smooth sign: at ``|xrd| = v_s`` the Coulomb term is 76 % of
``Fc``, at ``3*v_s`` 99.5 %. The default, :data:`DEFAULT_WIDTH_M_PER_S` = 1 mm/s, is about the
change of the reference velocity over one 100 Hz period at the default sine's reversal
(``0.135 m/s^2 * 10 ms = 1.35 mm/s``): the sign flips within about one sample, as the plant's
(ideal Coulomb) friction does. Measured in the ideal loop at 100 Hz (sine, plant friction 2 N and
5 N*s/m, model set C with the same friction; tests/test_friction_model.py), sine RMS [mm] on
C / C1 / C2:

======================  ======================  ======================  ======================
width v_s               none (no friction)      3 mm/s (issue 20)       1 mm/s (default)
======================  ======================  ======================  ======================
NDOBC ``100hz``         0.0189 0.0200 0.0185    0.0132 0.0135 0.0135    0.0109 0.0102 0.0122
fair PID                0.0399 0.0441 0.0367    0.0117 0.0158 0.0091    0.0055 0.0097 0.0055
======================  ======================  ======================  ======================

With the friction in its model, NDOBC's error away from the reversals is the one it has on a
frictionless plant (C2: 0.0128 mm both ways, 3 rad/s fundamental): what is left is the sampled
loop's, not the friction's. The sign is taken of the
reference velocity, not of the measured or estimated one: the reference is noise-free and known
ahead, so the term is a feedforward that cannot chatter or feed back (a Coulomb term on the
*estimated* velocity inside the rig estimator diverged, issue 20). ``f_fric`` is positive when the
reference moves up (friction then pulls down, and the muscle has to supply it).

Each controller with a model adds ``f_fric`` to the force its model asks for (NDOBC's ``H0``, the
fair PID's inverse-model feedforward, the rig estimator's wrapped law): the observer or estimator
then estimates only what the model leaves out. :func:`friction_force` is the law, written once; it
runs on floats and on arrays of N lanes (:mod:`pm_mujoco.core.arrays`).

The values come from the controller's model: a muscle file's ``coulomb_n`` and ``viscous_ns_per_m``
(which ``identify`` writes), else set C's plant defaults (2 N, 5 N*s/m); see
:meth:`FrictionModel.from_spec`.
"""

from __future__ import annotations

from typing import NamedTuple

from pm_mujoco.core.arrays import tanh
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import PlantConfig, check_range

__all__ = [
    "DEFAULT_COULOMB_N",
    "DEFAULT_VISCOUS_NS_PER_M",
    "DEFAULT_WIDTH_M_PER_S",
    "FrictionModel",
    "as_friction_model",
    "friction_force",
    "friction_model",
]

#: Width ``v_s`` of the smooth sign [m/s]: 1 mm/s (the module docstring gives the measurements).
DEFAULT_WIDTH_M_PER_S = 0.001

#: Set C's plant friction: Coulomb [N] and viscous [N*s/m] (the :class:`PlantConfig` defaults).
DEFAULT_COULOMB_N = PlantConfig().coulomb_friction_n
DEFAULT_VISCOUS_NS_PER_M = PlantConfig().viscous_friction_ns_per_m


class FrictionModel(NamedTuple):
    """The controller's friction: ``Fc*tanh(xrd/v_s) + c*xrd`` [N] (:func:`friction_force`).

    Build it with :func:`friction_model` (which checks the ranges) or :meth:`from_spec`.
    """

    coulomb_n: float = DEFAULT_COULOMB_N  #: Coulomb level Fc [N]
    viscous_ns_per_m: float = DEFAULT_VISCOUS_NS_PER_M  #: viscous coefficient c [N*s/m]
    width_m_per_s: float = DEFAULT_WIDTH_M_PER_S  #: smooth-sign width v_s [m/s]

    @classmethod
    def from_spec(cls, spec, width_m_per_s: float = DEFAULT_WIDTH_M_PER_S) -> FrictionModel:
        """The friction of a :class:`~pm_mujoco.core.muscle_files.MuscleSpec` (the controller's model).

        The file's ``coulomb_n`` and ``viscous_ns_per_m`` where it gives them, else set C's
        plant defaults (2 N, 5 N*s/m).
        """
        coulomb = getattr(spec, "coulomb_n", None)
        viscous = getattr(spec, "viscous_ns_per_m", None)
        return friction_model(
            DEFAULT_COULOMB_N if coulomb is None else coulomb,
            DEFAULT_VISCOUS_NS_PER_M if viscous is None else viscous,
            width_m_per_s,
        )

    def to_dict(self) -> dict[str, float]:
        """The three values by name (for gains files and run metadata)."""
        return {k: float(v) for k, v in self._asdict().items()}


def friction_model(
    coulomb_n: float = DEFAULT_COULOMB_N,
    viscous_ns_per_m: float = DEFAULT_VISCOUS_NS_PER_M,
    width_m_per_s: float = DEFAULT_WIDTH_M_PER_S,
) -> FrictionModel:
    """A validated :class:`FrictionModel`.

    Parameters
    ----------
    coulomb_n : float
        Coulomb level ``Fc`` [N], in [0, 100] (the range of ``PlantConfig.coulomb_friction_n``).
    viscous_ns_per_m : float
        Viscous coefficient ``c`` [N*s/m], in [0, 1000].
    width_m_per_s : float
        Width ``v_s`` of the smooth sign [m/s], in (0, 1].

    Raises
    ------
    ValueError
        A value outside its range (the message names it).
    """
    return FrictionModel(
        check_range("coulomb_n", coulomb_n, 0.0, 100.0, unit="N"),
        check_range("viscous_ns_per_m", viscous_ns_per_m, 0.0, 1000.0, unit="N*s/m"),
        check_range("width_m_per_s", width_m_per_s, 0.0, 1.0, low_open=True, unit="m/s"),
    )


def as_friction_model(value, name: str = "friction") -> FrictionModel | None:
    """A switch or a model as a :class:`FrictionModel` or ``None`` (off).

    Parameters
    ----------
    value : None, bool, FrictionModel or a sequence of three numbers
        ``None``/``False``: off; ``True``: set C's plant friction (:class:`FrictionModel` defaults);
        a :class:`FrictionModel` as it is; ``(coulomb_n, viscous_ns_per_m, width_m_per_s)`` (e.g.
        read back from JSON) checked by :func:`friction_model`.
    name : str
        The parameter's name in errors.

    Raises
    ------
    ValueError
        Any other value (the message names ``name``).
    """
    if value is None or value is False:
        return None
    if value is True:
        return FrictionModel()
    if isinstance(value, FrictionModel):
        return value
    if isinstance(value, (list, tuple)) and len(value) == 3:
        try:
            return friction_model(*value)
        except ValueError as exc:
            raise ParameterError(name, str(exc)) from None
    raise ParameterError(
        name, f"must be a bool, a FrictionModel or None (friction in the controller's model), got {value!r}"
    )


def friction_force(friction: FrictionModel, xrd_m_per_s):
    """The force friction takes along the reference, ``Fc*tanh(xrd/v_s) + c*xrd`` [N].

    Parameters
    ----------
    friction : FrictionModel
    xrd_m_per_s : float or numpy.ndarray
        Reference velocity [m/s], one lane or N.

    Returns
    -------
    float or numpy.ndarray
        [N], positive for an upward reference velocity (the force the muscle must add).
    """
    return friction.coulomb_n * tanh(xrd_m_per_s / friction.width_m_per_s) + friction.viscous_ns_per_m * xrd_m_per_s
