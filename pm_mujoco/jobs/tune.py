"""The tuning job of ``pm-mujoco tune``.

:func:`run_tuning` runs :func:`pm_mujoco.design.tuning.tune` for one controller from its documented
start (:data:`TUNING_SETUPS`, docs/design.md section 10) on a given model and control rate.
With ``out`` it is resumable: every radius, cost and verification the search computes is a
chunk of a :class:`~pm_mujoco.jobs.checkpoint.Checkpoint` in ``out`` (kind ``"tune"``), written
atomically as soon as it is known. The search is deterministic, so a resumed run replays it:
the chunk with sequence number ``i`` answers the ``i``-th computation (checked: the same kind
and the same candidate), and the computations after the last chunk are run. Each radius
chunk also holds the batched Jacobians its fixed-point search ended with, which start the
next candidate's search (:func:`pm_mujoco.design.tuning.corner_radii`); restoring them makes the
resumed radii equal to the uninterrupted ones to the bit. Only the newest Jacobians can be
needed, so the chunk that held the previous ones is rewritten without them (about 100 kB
each); a stop between the two writes leaves both, which is harmless.

:func:`gains_json` and :func:`report_markdown` turn the result into ``gains.json``
(:mod:`pm_mujoco.design.gains_file`) and ``report.md``; both say which uncertainty box was used
and the verdict, ``"meets the margin"`` or ``"best effort"`` (with the checks that fail).

The uncertainty box (:func:`tuning_box`): the corners of the radius check and of the
verification are those of a box about the model whose relative half-width per coefficient is

* ``box_pct`` / 100 for every coefficient, when given (``tune --box PCT``);
* else, for a muscle file with ``ci95_relative`` (written by ``pm-mujoco identify``), each
  coefficient's 95 % confidence half-width times :data:`BOX_WIDENING` (3: the identification's
  uncertainty treats the residual as white, a lower bound), at least :data:`BOX_FLOOR` (2 %)
  and at most :data:`BOX_CEILING` (50 %);
* else (set C, C1, C2, a file without intervals) :data:`~pm_mujoco.design.tuning.DEFAULT_BOX`, +-10 %.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.names import display_name
from pm_mujoco.core.errors import ParameterError
from pm_mujoco.core.params import MuscleParams
from pm_mujoco.core.rig_profile import Rig
from pm_mujoco.design.gains_file import gain_units, gains_document
from pm_mujoco.design.tuning import (
    CORNER_RMS_FLOOR_MM,
    CORNER_SPREAD_LIMIT,
    COST_SCALES,
    DEFAULT_BOX,
    OPERATING_POINTS_M,
    RADIUS_LIMITS,
    TuningResult,
    tune,
)
from pm_mujoco.jobs.checkpoint import Checkpoint, ChunkSequence, StopOnSignals

__all__ = [
    "BEST_EFFORT_EXIT",
    "BOX_CEILING",
    "BOX_FLOOR",
    "BOX_WIDENING",
    "PID_SEARCH_START",
    "RIG_RADIUS_LIMITS",
    "RIG_TUNING_SETUPS",
    "TUNING_SETUPS",
    "TuningBox",
    "TuningSetup",
    "clip_to_bounds",
    "controller_factory",
    "corner_table",
    "default_method",
    "failure_lines",
    "gains_json",
    "input_gain_ratio",
    "report_markdown",
    "run_tuning",
    "setup_for",
    "tuning_box",
    "tuning_checkpoint",
    "tuning_config",
    "verification_figure",
]


#: Factor on an identification's 95 % confidence half-width giving the box's half-width.
BOX_WIDENING = 3.0
#: Smallest half-width of a box taken from confidence intervals (+-2 %).
BOX_FLOOR = 0.02
#: Largest half-width of a box taken from confidence intervals or given (+-50 %).
BOX_CEILING = 0.5
#: Exit code of ``pm-mujoco tune`` for a best effort (no candidate met the margin; the files are written).
BEST_EFFORT_EXIT = 3


@dataclass(frozen=True)
class TuningBox:
    """The uncertainty box of a tuning: a relative half-width per coefficient and where it came from.

    Attributes
    ----------
    spread : dict of str to float
        Relative half-width of each coefficient (``COEFFICIENT_NAMES``), in (0, :data:`BOX_CEILING`].
    source : str
        ``"default"`` (+-10 %), ``"--box"`` (given) or ``"confidence intervals"`` (the muscle file's).
    ci95_relative : dict or None
        The muscle file's intervals it was widened from (``source == "confidence intervals"``).
    box_pct : float or None
        The ``--box`` given [%] (``source == "--box"``).
    """

    spread: dict[str, float]
    source: str
    ci95_relative: dict[str, float] | None = None
    box_pct: float | None = None

    def describe(self) -> str:
        """The box in one sentence, for the report."""
        if self.source == "--box":
            return f"+-{self.box_pct:g} % per coefficient (`--box {self.box_pct:g}`)"
        if self.source == "default":
            return f"+-{DEFAULT_BOX * 100:g} % per coefficient (the default)"
        return (
            f"from the muscle file's 95 % confidence intervals (`ci95_relative`) x {BOX_WIDENING:g}, at least "
            f"+-{BOX_FLOOR * 100:g} % and at most +-{BOX_CEILING * 100:g} % per coefficient"
        )

    def to_dict(self) -> dict:
        """The box as JSON (``gains.json``'s ``tuning.box``)."""
        return {
            "source": self.source,
            "relative_half_width": dict(self.spread),
            **({"ci95_relative": dict(self.ci95_relative)} if self.ci95_relative is not None else {}),
            **(
                {"widening": BOX_WIDENING, "floor": BOX_FLOOR, "ceiling": BOX_CEILING}
                if self.source == "confidence intervals"
                else {}
            ),
        }


def tuning_box(ci95_relative: dict | None = None, box_pct: float | None = None) -> TuningBox:
    """The uncertainty box of a tuning (module docstring): ``box_pct`` if given, else from
    ``ci95_relative`` (a muscle file's), else +-10 %.

    Parameters
    ----------
    ci95_relative : dict of str to float, optional
        Each coefficient's 95 % confidence half-width over its magnitude
        (:attr:`pm_mujoco.core.muscle_files.MuscleSpec.ci95_relative`).
    box_pct : float, optional
        The box's half-width [%] for every coefficient, in (0, 50].

    Raises
    ------
    ValueError
        ``box_pct`` out of range (the message names ``box_pct``).
    """
    from pm_mujoco.core.params import COEFFICIENT_NAMES, check_range

    if box_pct is not None:
        pct = check_range("box_pct", box_pct, 0.0, BOX_CEILING * 100, low_open=True, unit="%")
        return TuningBox(dict.fromkeys(COEFFICIENT_NAMES, pct / 100.0), "--box", box_pct=pct)
    if ci95_relative is None:
        return TuningBox(dict.fromkeys(COEFFICIENT_NAMES, DEFAULT_BOX), "default")
    spread = {n: min(BOX_CEILING, max(BOX_FLOOR, BOX_WIDENING * float(ci95_relative[n]))) for n in COEFFICIENT_NAMES}
    return TuningBox(spread, "confidence intervals", {n: float(ci95_relative[n]) for n in COEFFICIENT_NAMES})


@dataclass(frozen=True)
class TuningSetup:
    """The documented start of one controller's tuning.

    Attributes
    ----------
    start : dict
        Starting gains of the search (their order is the search's coordinate order).
    fixed : dict
        Gains held constant.
    max_evaluations : int
        Nelder-Mead budget per radius limit used for the shipped gains.
    max_verifications : int
        Candidates verified per radius limit.
    scale_to_model : bool
        Multiply the start by :func:`input_gain_ratio` of the tuned model (gains in pressure
        units, whose loop gain scales with the muscle's pressure-to-force gain).
    radius_limits : tuple of float
        The radius limits tried in turn (:data:`~pm_mujoco.design.tuning.RADIUS_LIMITS` in the ideal loop).
    """

    start: dict[str, float]
    fixed: dict[str, float]
    max_evaluations: int = 100
    max_verifications: int = 10
    scale_to_model: bool = False
    radius_limits: tuple[float, ...] = RADIUS_LIMITS

    def start_for(self, model: MuscleParams) -> dict[str, float]:
        """The search's start for ``model``: :attr:`start`, scaled if :attr:`scale_to_model`."""
        if not self.scale_to_model:
            return dict(self.start)
        ratio = input_gain_ratio(model)
        return {name: value * ratio for name, value in self.start.items()}


def input_gain_ratio(model: MuscleParams) -> float:
    """Set C's pressure-to-force gain over ``model``'s, averaged over ``OPERATING_POINTS_M``.

    The gain is ``dF/dP = F1 - K1*x`` at rest [N/Pa] (:func:`~pm_mujoco.core.force_law.muscle_gain_bias`).
    A PID's gains are in pressure units, so the same loop on ``model`` needs them multiplied by
    about this ratio (1 for set C; 1.25 for a muscle whose F1 and K1 are set C's x0.8).

    Raises
    ------
    ValueError
        If ``model``'s gain is not positive at an operating point (no pressure moves it there).
    """
    from pm_mujoco.core.force_law import muscle_gain_bias
    from pm_mujoco.core.params import muscle_set

    reference = muscle_set("C")
    ratios = []
    for x in OPERATING_POINTS_M:
        gain = muscle_gain_bias(model, x, 0.0)[0]
        if not gain > 0.0:
            raise ParameterError(
                "model", f"its pressure-to-force gain F1 - K1*x must be > 0 N/Pa at x = {x} m, got {gain!r}"
            )
        ratios.append(muscle_gain_bias(reference, x, 0.0)[0] / gain)
    return float(np.mean(ratios))


#: The fair PID's search start on set C (``pm-mujoco tune --controller pid --method search``): the
#: gains the ``pid-plain`` search below found on set C. The feedforward depends on the reference
#: only, so the fair PID's linearised loop is the plain one's and they are a stable start of its search.
PID_SEARCH_START: dict[str, float] = {"kp": 5.01208e6, "ki": 3.92752e8, "kd": 5.73581e4}

#: The search's starts (``--method search``, docs/design.md section 10). NDOBC: an earlier 100 Hz
#: hand design, ``c1`` held at 10 N/m (it cancels out of the continuous-time estimate dynamics).
#: ``pid-plain`` (the constant bias): a slow, stable PID. ``pid`` (around the model's inverse-model
#: feedforward): :data:`PID_SEARCH_START` scaled by :func:`input_gain_ratio`. ADRC: the best point of
#: a coarse grid; the ten best candidates sit on a period-2 limit cycle of the step on some corners,
#: so the search verifies further down the ranking. The shipped gains (``100hz``, ``PID_GAINS``,
#: ``ADRC_GAINS``) are the design's (``--method design``, the default), not the search's.
TUNING_SETUPS: dict[str, TuningSetup] = {
    "ndobc": TuningSetup(start={"K": 100.0, "Kp": 500.0, "c2": 60.0}, fixed={"c1": 10.0}),
    "pid": TuningSetup(start=dict(PID_SEARCH_START), fixed={}, scale_to_model=True),
    "pid-plain": TuningSetup(start={"kp": 1.0e6, "ki": 1.0e8, "kd": 2.0e4}, fixed={}),
    "adrc": TuningSetup(
        start={"w_cl": 60.0, "k_eso": 4.0, "b0": 3.0e-3}, fixed={}, max_evaluations=60, max_verifications=60
    ),
}


def default_method(kind: str, rig: Rig | None = None) -> str:
    """``tune``'s method when ``--method`` is not given: ``"design"`` for the kinds
    :mod:`pm_mujoco.design.gain_design` designs in the ideal loop and
    :mod:`pm_mujoco.design.rig_design` on a rig profile, else ``"search"`` (plug-ins: they have
    only their ``TUNABLE_GAINS`` bounds)."""
    from pm_mujoco.design.gain_design import DESIGN_KINDS
    from pm_mujoco.design.rig_design import RIG_DESIGN_KINDS

    ideal = rig is None or rig.is_ideal
    return "design" if kind in (DESIGN_KINDS if ideal else RIG_DESIGN_KINDS) else "search"


def verification_figure(result: TuningResult, kind: str, *, model_name: str, path, rig: Rig | None = None) -> Path:
    """``verification.png``: the 64-corner verification of the result, per reference."""
    from pm_mujoco.views.style import save_figure
    from pm_mujoco.views.tuning_figures import tuning_verification_figure

    fig = tuning_verification_figure(
        result,
        title=f"{display_name(kind)}{' (rig)' if rig is not None and not rig.is_ideal else ''} tuned for "
        f"model {model_name}: 64 corners, with friction",
        spread_limit=CORNER_SPREAD_LIMIT,
        floor_mm=CORNER_RMS_FLOOR_MM,
    )
    return save_figure(fig, path)


#: Radius limits on a rig profile: from 1.0 (stable on every corner, no margin); no design of
#: the rig family reached 0.95 on all 64 corners with RIG's delay and lag (docs/design.md, section 18).
RIG_RADIUS_LIMITS = (1.0, 0.98, 0.96)


#: Rig keys the search holds at the preset's value: the soft start [s] and the NDOBC estimator's
#: stiffness-term rate [1/(m^2*s)] (a learning rate, not a loop gain: the radius freezes its slope).
_RIG_FIXED_KEYS = ("start_blend_s", "stiffness_rate")


def _rig_setup(kind: str) -> TuningSetup:
    """A rig variant's documented start: its ``RIG_PRESETS`` entry, :data:`_RIG_FIXED_KEYS` held fixed."""
    from controllers.presets import RIG_PRESETS

    gains = dict(RIG_PRESETS[kind])
    fixed = {key: gains.pop(key) for key in _RIG_FIXED_KEYS if key in gains}
    return TuningSetup(start=gains, fixed=fixed, max_evaluations=80, radius_limits=RIG_RADIUS_LIMITS)


#: The starts on a rig profile (``tune --rig``): the shipped ``rig`` presets; ``pid-plain`` has
#: no rig variant.
RIG_TUNING_SETUPS: dict[str, TuningSetup] = {kind: _rig_setup(kind) for kind in ("ndobc", "pid")}


def setup_for(kind: str, rig: Rig | None = None) -> TuningSetup:
    """The documented setup of ``kind`` in the ideal loop (``rig`` None or ideal) or on a rig profile.

    Raises
    ------
    ValueError
        Unknown ``kind``, or ``pid-plain`` on a rig (it has no rig variant).
    """
    from controllers.plugin import is_plugin_spec, tunable_gains

    if is_plugin_spec(kind):
        bounds = tunable_gains(kind)
        if not bounds:
            raise ParameterError(
                "controller",
                f"{kind} declares no TUNABLE_GAINS: tune searches the gains a plug-in's factory declares "
                "with their (low, high) bounds (docs/plugins.md)",
            )
        # the search starts at the geometric middle of each gain's bounds (it runs on log gains)
        return TuningSetup(start={name: math.sqrt(lo * hi) for name, (lo, hi) in bounds.items()}, fixed={})
    if kind not in TUNING_SETUPS:
        raise ParameterError("controller", f"must be one of {', '.join(TUNING_SETUPS)}, got {kind!r}")
    if rig is None or rig.is_ideal:
        return TUNING_SETUPS[kind]
    if kind not in RIG_TUNING_SETUPS:
        raise ParameterError("controller", f"{kind} has no rig variant; on a rig tune one of ndobc, pid")
    return RIG_TUNING_SETUPS[kind]


def clip_to_bounds(kind: str, gains: dict[str, float]) -> dict[str, float]:
    """A plug-in's gains clipped to its ``TUNABLE_GAINS`` bounds (the search runs unbounded on log gains)."""
    from controllers.plugin import tunable_gains

    bounds = tunable_gains(kind)
    return {name: min(max(float(v), bounds[name][0]), bounds[name][1]) for name, v in gains.items()}


def controller_factory(
    kind: str, model: MuscleParams, control_rate_hz: float, rig: Rig | None = None, friction=None
) -> Callable[[dict], object]:
    """``factory(gains) -> Controller`` for :func:`~pm_mujoco.design.tuning.tune`: ``kind`` on ``model`` at the rate.

    On a rig profile (``rig`` not ideal) the controller is ``kind``'s rig variant (the law
    behind the rig estimator, :func:`controllers.make_controller` with ``preset="rig"``). The
    search gives every gain of the law, so the preset's gains are all overridden. ``friction``
    (a :class:`~pm_mujoco.core.friction.FrictionModel`) is the friction in the controller's
    model (``None``: none; ``ndobc`` and ``pid`` only).
    """
    from controllers import make_controller
    from controllers.plugin import is_plugin_spec

    setup_for(kind, rig)  # refuses a kind that is not tuned, and pid-plain on a rig
    if is_plugin_spec(kind):  # a plug-in gets its gains within its declared bounds, and the rig profile
        return lambda gains: make_controller(
            kind, gains=clip_to_bounds(kind, gains), model=model, control_rate_hz=control_rate_hz, rig=rig
        )
    options = {"preset": "rig", "rig": rig} if rig is not None and not rig.is_ideal else {}
    options["friction"] = friction
    return lambda gains: make_controller(kind, gains=gains, model=model, control_rate_hz=control_rate_hz, **options)


def tuning_config(
    kind: str,
    model_name: str,
    model: MuscleParams,
    control_rate_hz: float,
    max_evaluations: int,
    rig: Rig | None = None,
    friction=None,
    box: TuningBox | None = None,
) -> dict:
    """Everything a tuning's result depends on, as JSON: what a checkpoint must match to resume.

    With ``friction`` (the model's friction) ``tune`` also holds ``friction``; without, the
    configuration is as it was before friction models existed. ``box`` (default +-10 %) is
    held as ``box_pct`` (the ``--box`` given, else ``None``) and ``corner_box``, its half-widths."""
    import mujoco
    import scipy

    rig = None if rig is None or rig.is_ideal else rig
    setup = setup_for(kind, rig)
    box = tuning_box() if box is None else box
    return {
        "tune": {
            "controller": kind,
            "model": model_name,
            "muscle": dataclasses.asdict(model),
            "control_rate_hz": float(control_rate_hz),
            "max_evaluations": int(max_evaluations),
            "max_verifications": setup.max_verifications,
            "start": setup.start_for(model),
            "fixed": dict(setup.fixed),
            "radius_limits": list(setup.radius_limits),
            "rig_profile": {} if rig is None else rig.as_dict(),
            "operating_points_m": list(OPERATING_POINTS_M),
            "cost_scales": list(COST_SCALES),
            "corner_spread_limit": CORNER_SPREAD_LIMIT,
            "corner_rms_floor_mm": CORNER_RMS_FLOOR_MM,
            "box_pct": box.box_pct,
            "corner_box": box.to_dict(),  # after box_pct in the manifest's key order: a refusal names --box
            **({} if friction is None else {"friction": friction.to_dict()}),
        },
        "versions": {"mujoco": mujoco.__version__, "numpy": np.__version__, "scipy": scipy.__version__},
    }


#: The computations of the search, as :meth:`~pm_mujoco.jobs.checkpoint.ChunkSequence.describe` lists them.
_STEP_WORDS = {
    "radius": ("radius", "radii"),
    "cost": ("cost", "costs"),
    "verify": ("verification", "verifications"),
    "verify-all": ("full verification", "full verifications"),
}


def tuning_checkpoint(
    directory: str | Path,
    config: dict,
    *,
    max_evaluations: int,
    resume: bool = False,
    stop: StopOnSignals | None = None,
) -> ChunkSequence:
    """The search's chunks in ``directory``: a :class:`~pm_mujoco.jobs.checkpoint.ChunkSequence` of kind ``"tune"``.

    Computation ``i`` of the search (a radius, a cost or a verification) is chunk ``i``; the
    Jacobians are kept in the newest radius chunk only (see the module docstring).

    Parameters
    ----------
    directory : str or Path
    config : dict
        :func:`tuning_config`.
    max_evaluations : int
        Bounds the number of chunks: at most one radius and one cost per distinct candidate
        and ``max_verifications`` verifications per radius limit.
    resume : bool
        Keep the chunks in ``directory`` (of the same ``config``) instead of starting over.
    stop : StopOnSignals, optional
        Polled at every computation (and by :meth:`~pm_mujoco.jobs.checkpoint.ChunkSequence.check_stop`).
    """
    tune_cfg = config["tune"]
    # + a best effort's cost and full verification
    n_chunks = (2 * max_evaluations + tune_cfg["max_verifications"]) * len(tune_cfg["radius_limits"]) + 2
    checkpoint = Checkpoint.open(directory, kind="tune", config=config, n_chunks=n_chunks, resume=resume)
    return ChunkSequence(checkpoint, stop=stop, newest_only=("jacobian",), words=_STEP_WORDS)


def run_tuning(
    kind: str,
    *,
    model_name: str = "C",
    model: MuscleParams | None = None,
    control_rate_hz: float = 100.0,
    max_evaluations: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    stop: StopOnSignals | None = None,
    log: Callable[[str], None] | None = None,
    progress: bool = False,
    rig: Rig | None = None,
    friction=None,
    box: TuningBox | None = None,
    method: str | None = None,
) -> tuple[TuningResult, ChunkSequence]:
    """Tune ``kind`` by design (:mod:`pm_mujoco.design.gain_design`) or by :func:`pm_mujoco.design.tuning.tune`
    from its documented start (``method``, default :func:`default_method`).

    Parameters
    ----------
    kind : {"ndobc", "pid", "pid-plain", "adrc"} or FILE.py:FACTORY
    model_name : str
        The model's name, for the files (``"C"``, ``"C1"``, ``"C2"``).
    model : MuscleParams, optional
        The controller's model and the centre of the corners (default set C).
    control_rate_hz : float
        Control rate [Hz] (> 0).
    max_evaluations : int, optional
        Nelder-Mead budget per radius limit (default that of :data:`TUNING_SETUPS`, 100).
    out : str or Path, optional
        Checkpoint folder (see the module docstring); ``None``: nothing is saved.
    resume : bool
        Continue the tuning checkpointed in ``out``.
    stop : StopOnSignals, optional
        Polled between computations and after every control period of a rollout; once set,
        :class:`~pm_mujoco.jobs.checkpoint.Interrupted` is raised (``kept``: the chunks on disk).
    log : callable, optional
        One line per evaluation and verification (:func:`~pm_mujoco.design.tuning.tune`'s ``log``).
    progress : bool
        A tqdm counter of the computations on stderr.
    rig : Rig, optional
        Tune ``kind``'s rig variant on this profile (``ndobc`` or ``pid``; its documented start
        is the ``rig`` preset, the radius limits :data:`RIG_RADIUS_LIMITS`); ``None`` or an
        ideal profile: the ideal loop.
    friction : FrictionModel, optional
        Friction in the controller's model (:mod:`pm_mujoco.core.friction`; ``ndobc`` and
        ``pid`` only); ``None`` (default): none.
    box : TuningBox, optional
        The uncertainty box (:func:`tuning_box`; default +-10 %).
    method : {"search", "design"}, optional
        ``"search"``: the Nelder-Mead procedure above; ``"design"``: the gains from the model by
        pole placement (:func:`pm_mujoco.design.gain_design.design_tuning_result`: ideal loop,
        ``ndobc``, ``pid``, ``pid-plain``, ``adrc``; on a rig
        :func:`pm_mujoco.design.rig_design.rig_design_tuning_result`: ``ndobc``, ``pid``),
        nothing checkpointed. Default :func:`default_method` (``"search"`` with ``resume``: only
        the search is checkpointed).

    Returns
    -------
    result : TuningResult
    steps : ChunkSequence
        What was loaded and computed (its ``checkpoint`` is ``None`` without ``out``).

    Raises
    ------
    ValueError
        Unknown controller, bad rate or budget.
    CheckpointError
        ``resume`` without a checkpoint in ``out`` or with one of another configuration.
    Interrupted
        On a stop request; its ``kept`` is the number of computations on disk and its
        ``detail`` says which (``"12 radii, 11 costs, 1 verification"``).

    A result that does not meet the margin is returned too (``result.meets_margin`` False:
    the best effort, :func:`pm_mujoco.design.tuning.tune`).
    """
    from tqdm import tqdm

    from pm_mujoco.core.params import PlantConfig, check_range, muscle_set
    from pm_mujoco.sim.rollout import control_substeps

    if rig is not None and not isinstance(rig, Rig):
        raise ParameterError("rig", f"must be a pm_mujoco.core.rig_profile.Rig or None, got {rig!r}")
    rig = None if rig is None or rig.is_ideal else rig
    setup = setup_for(kind, rig)
    model = muscle_set("C") if model is None else model
    rate = check_range("control_rate_hz", control_rate_hz, 0.0, 1.0e4, low_open=True, unit="Hz")
    control_substeps(rate, PlantConfig().timestep_s)  # a whole number of physics steps per period
    budget = setup.max_evaluations if max_evaluations is None else max_evaluations
    if isinstance(budget, bool) or not isinstance(budget, int) or not 1 <= budget <= 10_000:
        raise ParameterError("max_evaluations", f"must be an integer in [1, 10000], got {budget!r}")
    if resume and out is None:
        raise ValueError("Parameter `resume`: needs an `out` folder to resume from, got out=None")
    if friction is not None:
        from controllers.presets import FRICTION_KINDS
        from pm_mujoco.core.friction import FrictionModel

        if not isinstance(friction, FrictionModel):
            raise ParameterError("friction", f"must be a FrictionModel or None, got {friction!r}")
        if kind not in FRICTION_KINDS:
            raise ParameterError("friction", f"{kind} has no model along the reference (ndobc, pid only)")

    box = tuning_box() if box is None else box
    if not isinstance(box, TuningBox):
        raise ParameterError("box", f"must be a TuningBox (pm_mujoco.jobs.tune.tuning_box) or None, got {box!r}")
    if method is None:
        method = "search" if resume else default_method(kind, rig)
    if method == "design":
        from pm_mujoco.design.gain_design import DESIGN_KINDS, design_tuning_result
        from pm_mujoco.design.rig_design import rig_design_tuning_result

        if kind not in DESIGN_KINDS:
            raise ParameterError("method", f"design: {', '.join(DESIGN_KINDS)} only")
        if rig is not None:  # pm_mujoco.design.rig_design, under the first rig radius limit
            result = rig_design_tuning_result(
                kind, model, rig=rig, control_rate_hz=rate, friction=friction, box=box.spread,
                radius_limit=RIG_RADIUS_LIMITS[0], log=log,
            )  # fmt: skip
            return result, ChunkSequence(None, stop=stop, words=_STEP_WORDS)
        result = design_tuning_result(kind, model, control_rate_hz=rate, friction=friction, box=box.spread, log=log)
        return result, ChunkSequence(None, stop=stop, words=_STEP_WORDS)
    if method != "search":
        raise ParameterError("method", f"must be 'search' or 'design', got {method!r}")
    if out is None:
        steps = ChunkSequence(None, stop=stop, words=_STEP_WORDS)
    else:
        config = tuning_config(kind, model_name, model, rate, budget, rig, friction, box)
        steps = tuning_checkpoint(out, config, max_evaluations=budget, resume=resume, stop=stop)
    bar = tqdm(desc=f"tune {kind}", unit=" step", file=sys.stderr, disable=not progress)

    def on_period(amount: int = 1) -> None:
        steps.check_stop()

    def recall(what, key, compute):
        payload = steps(what, key, compute)
        bar.set_postfix_str(f"{what}", refresh=False)
        bar.update(1)
        return payload

    try:
        result = tune(
            controller_factory(kind, model, rate, rig, friction),
            setup.start_for(model),
            fixed=setup.fixed,
            max_evaluations=budget,
            max_verifications=setup.max_verifications,
            model=model,
            control_rate_hz=rate,
            memo=recall,
            progress=on_period,
            log=log,
            radius_limits=setup.radius_limits,
            rig=rig,
            box=box.spread,
        )
    finally:
        bar.close()
    from controllers.plugin import is_plugin_spec

    if is_plugin_spec(kind):  # report the gains the controller ran with
        result = dataclasses.replace(result, gains=clip_to_bounds(kind, result.gains))
    return result, steps


def _number_or_null(value: float) -> float | None:
    """A float for JSON: ``None`` (null) when not finite (a run that stopped, no radius limit)."""
    return float(value) if math.isfinite(value) else None


def corner_table(result: TuningResult) -> list[dict]:
    """Each corner's worst radius and sine and step RMS [mm] (``None``: the run hit the safety stop)."""
    rms = {(r[0], r[1]): (math.nan if r[2] else r[3]) for r in result.runs}
    return [
        {
            "corner": label,
            "radius": _number_or_null(radius),
            "sine_rms_mm": _number_or_null(rms.get(("sine", label), math.nan)),
            "step_rms_mm": _number_or_null(rms.get(("step", label), math.nan)),
        }
        for label, radius in result.corner_radii
    ]


def failure_lines(result: TuningResult) -> list[str]:
    """The checks a best effort fails, one line each (empty when the margin is met)."""
    lines = []
    for what, corner, value, bound in result.failures:
        if what == "radius":
            lines.append(f"{corner}: radius {value:.4f}, not below the limit {bound:.2f} (by {value - bound:+.4f})")
        elif not math.isfinite(value):
            lines.append(f"{corner}: {what} hit the safety stop")
        else:
            lines.append(
                f"{corner}: {what} RMS {value:.4g} mm above the spread bound {bound:.4g} mm (x{value / bound:.3g})"
            )
    return lines


def gains_json(
    result: TuningResult,
    kind: str,
    *,
    model_name: str,
    model: MuscleParams,
    control_rate_hz: float,
    rig: Rig | None = None,
    friction=None,
    box: TuningBox | None = None,
    method: str = "search",
) -> dict:
    """The ``gains.json`` object of a tuning result (:func:`pm_mujoco.design.gains_file.gains_document`).

    ``friction``: the friction in the model the gains were tuned with (recorded in the file).
    ``verdict`` is ``"meets the margin"`` or ``"best effort"`` (``radius_limit`` is then
    ``null`` if no candidate was under any limit); ``tuning.box`` is the uncertainty box
    (:meth:`TuningBox.to_dict`, default +-10 %), ``tuning.corners`` each corner's radius and
    RMS, ``tuning.failures`` what a best effort fails; ``tuning.start`` and ``tuning.fixed``, the
    search's start and held gains, only for ``method="search"`` (a design starts from no gains)."""
    rig = None if rig is None or rig.is_ideal else rig
    setup = setup_for(kind, rig)
    box = tuning_box() if box is None else box
    return gains_document(
        kind,
        result.gains,
        control_rate_hz=control_rate_hz,
        model_name=model_name,
        model=model,
        extra={
            "verdict": result.verdict,
            "radius_limit": _number_or_null(result.radius_limit),
            "tuning": {
                **(
                    {"method": f"design (pm_mujoco.design.{'rig' if rig else 'gain'}_design)"}
                    if method == "design"
                    else {}
                ),
                "worst_corner_radius": _number_or_null(result.worst_radius),
                "worst_cost_rms_mm": result.cost_mm,
                "evaluations": result.evaluations,
                "rejected_candidates": result.rejected,
                "sine_corner_median_rms_mm": _number_or_null(result.corner_median_rms_mm),
                "sine_corner_worst_rms_mm": _number_or_null(result.corner_worst_rms_mm),
                "step_corner_median_rms_mm": _number_or_null(result.step_corner_median_rms_mm),
                "step_corner_worst_rms_mm": _number_or_null(result.step_corner_worst_rms_mm),
                **({"start": setup.start_for(model), "fixed": dict(setup.fixed)} if method == "search" else {}),
                "procedure": "pm_mujoco.design.tuning (docs/design.md, section 10)",
                "box": box.to_dict(),
                "failures": failure_lines(result),
                "corners": corner_table(result),
            },
        },
        rig=rig,
        friction=friction,
    )


def _mm(value: float) -> str:
    return "diverged" if not math.isfinite(value) else f"{value:.4g}"


def report_markdown(
    result: TuningResult,
    kind: str,
    *,
    model_name: str,
    control_rate_hz: float,
    max_evaluations: int,
    rig: Rig | None = None,
    friction=None,
    box: TuningBox | None = None,
    method: str = "search",
) -> str:
    """``report.md``: the verdict, the box, the radius limit used, the rejected count and the
    64-corner table (radius, sine and step RMS).

    With ``friction`` (the model's friction) the report says so under the title."""
    from pm_mujoco.core.params import COEFFICIENT_NAMES

    box = tuning_box() if box is None else box
    rig = None if rig is None or rig.is_ideal else rig
    setup = setup_for(kind, rig)
    units = gain_units(kind, on_rig=rig is not None)
    label = display_name(kind) + (" (rig variant)" if rig is not None else "")
    fixed = setup.fixed
    where = (
        ["", f"Every step ran on the rig profile {rig} (docs/design.md, section 18).", ""] if rig is not None else [""]
    )
    if friction is not None:
        where += [
            f"Friction in the controller's model (`--friction-comp`, pm_mujoco.core.friction): Coulomb "
            f"{friction.coulomb_n:g} N with a smooth sign of the reference velocity (width "
            f"{friction.width_m_per_s * 1e3:g} mm/s), viscous {friction.viscous_ns_per_m:g} N*s/m.",
            "",
        ]
    if result.meets_margin:
        verdict = [
            f"**Verdict: meets the margin.** Radius below {result.radius_limit:.2f} on all 64 corners and the "
            "verification passed (exit code 0).",
            "",
        ]
    else:
        failures = failure_lines(result)
        verdict = [
            "**Verdict: best effort.** No candidate passed the verification under any radius limit; these are the "
            f'best gains found (exit code {BEST_EFFORT_EXIT}; the gains file says `"verdict": "best effort"`). '
            f"{len(failures)} checks fail:",
            "",
            *(f"- {line}" for line in failures),
            "",
        ]
    box_rows = ["| coefficient | box half-width [%] |" + (" 95 % CI half-width [%] |" if box.ci95_relative else "")]
    box_rows.append("|---|---|" + ("---|" if box.ci95_relative else ""))
    for name in COEFFICIENT_NAMES:
        ci = f" {box.ci95_relative[name] * 100:.3g} |" if box.ci95_relative else ""
        box_rows.append(f"| `{name}` | {box.spread[name] * 100:.4g} |{ci}")
    lines = [
        f"# Tuning of {label} for model {model_name} at {control_rate_hz:g} Hz",
        *where,
        *verdict,
        f"Uncertainty box: {box.describe()}.",
        "",
        *box_rows,
        "",
        (
            f"Procedure: `pm_mujoco.design.{'rig' if rig else 'gain'}_design` (`--method design`): the sampled "
            "loop's poles placed at each bandwidth and damping of a grid, the spectral radius of each design on "
            "all 64 corners of the box above (at 2, 15 and 30 mm), then the lowest worst sine RMS over the model "
            "and the model x0.9 and x1.1 among the designs below the radius limit, verified in order of cost by "
            if method == "design"
            else "Procedure: `pm_mujoco.design.tuning` (docs/design.md, section 10): spectral radius below the "
            "radius limit on all 64 corners of the box of the model's coefficients above (at 2, 15 and 30 mm), "
            "then the lowest worst sine RMS over the model and the model x0.9 and x1.1 (Nelder-Mead on log-gains, "
            f"at most {max_evaluations} evaluations per limit), then "
        )
        + f"rollouts with friction on all 64 corners, sine and 15 mm step: no safety stop and, per reference, "
        f"worst corner RMS <= {CORNER_SPREAD_LIMIT:g} x median + {CORNER_RMS_FLOOR_MM:g} mm."
        + (
            ""
            if method == "design"
            else " Radius limits tried in turn: " + ", ".join(f"{v:.2f}" for v in setup.radius_limits) + "."
        ),
        "",
        "| | |",
        "|---|---|",
        f"| verdict | {result.verdict} |",
        f"| radius limit used | {'none' if not math.isfinite(result.radius_limit) else f'{result.radius_limit:.2f}'} |",
        f"| worst corner spectral radius | {result.worst_radius:.4f} |",
        f"| worst sine RMS over the cost's 3 plants | {result.cost_mm:.5f} mm |",
        f"| {'designs of the grid' if method == 'design' else 'distinct candidates'} evaluated "
        f"| {result.evaluations} |",
        f"| distinct candidates rejected by the verification | {result.rejected} |",
        "",
        "## Gains",
        "",
        "| gain | value | unit |",
        "|---|---|---|",
    ]
    for name, unit in units.items():
        note = " (held fixed)" if name in fixed else ""
        lines.append(f"| `{name}` | {result.gains[name]:.6g}{note} | {unit} |")
    lines += [
        "",
        "## Verification: 64 corners, with friction",
        "",
        "Worst spectral radius over the operating points, and RMS tracking error over t >= 1 s [mm], 10 s runs "
        "(\"diverged\": the safety stop); corner labels give the sign of each coefficient's change by the box's "
        "half-width.",
        "",
        "| corner | radius | sine RMS [mm] | step RMS [mm] |",
        "|---|---|---|---|",
    ]
    for row in corner_table(result):
        sine, step = (math.nan if row[k] is None else row[k] for k in ("sine_rms_mm", "step_rms_mm"))
        radius = "n/a" if row["radius"] is None else f"{row['radius']:.4f}"
        lines.append(f"| {row['corner']} | {radius} | {_mm(sine)} | {_mm(step)} |")
    lines += [
        f"| **median** | | {_mm(result.corner_median_rms_mm)} | {_mm(result.step_corner_median_rms_mm)} |",
        f"| **worst** | {result.worst_radius:.4f} | {_mm(result.corner_worst_rms_mm)} | "
        f"{_mm(result.step_corner_worst_rms_mm)} |",
        "",
    ]
    return "\n".join(lines)
