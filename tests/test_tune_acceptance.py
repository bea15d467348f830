"""Issue 20's acceptance: seeded muscles, excite -> identify -> tune (design), tracked on the true muscle.

Each muscle is :func:`~pm_mujoco.core.params.seeded_muscle` (every coefficient independently
0.8-1.2 x set C's). On it ``pm-mujoco excite`` logs 30 s (ideal rig), ``pm-mujoco identify``
writes ``fit/muscle.json`` with ``ci95_relative`` (so tune's box is from the intervals, at least
+-2 %), and ``pm-mujoco tune --controller ndobc`` and ``--controller pid`` (the default method:
the design) must meet the margin (exit 0). Then, on the TRUE muscle in the ideal loop, the
tuned gains track the sine without a safety stop to ``RMS_BOUNDS_MM`` (NDOBC 0.03 mm, the fair
PID 0.05 mm). The commands run in this process (``pm_mujoco.cli.main``), so no interpreter
starts per step.

Cost: one muscle is about 110 s of CPU (excite and identify about 7 s, each of the four designs
about 25 s, most of it its 128-run verification). All three seeds, ideal and rig, run by
default. The tests of one seed are one ``xdist_group`` (``tune_acceptance_seed_<seed>``): its
excite and identify run once, on one worker, and its four tunes share the compiled corner
models there; the three seeds run on the workers side by side (tests/conftest.py orders them
first). Every number of the path: ``python scripts/tune_seeded.py``.
"""

from __future__ import annotations

import json

import pytest

from pm_mujoco.cli import main
from pm_mujoco.core.muscle_files import save_muscle
from pm_mujoco.core.params import PlantConfig, seeded_muscle
from pm_mujoco.core.references import Sine

#: The acceptance bounds on the true muscle: the worst sine RMS over t >= 1 s [mm].
RMS_BOUNDS_MM = {"ndobc": 0.03, "pid": 0.05}
#: Seeds of the muscles.
SEEDS = (1, 2, 3)


@pytest.fixture(
    scope="module",
    params=[pytest.param(seed, marks=pytest.mark.xdist_group(f"tune_acceptance_seed_{seed}")) for seed in SEEDS],
    ids=str,
)
def identified(request, tmp_path_factory):
    """(seed, true muscle, folder, path of fit/muscle.json) after excite and identify."""
    seed = request.param
    root = tmp_path_factory.mktemp(f"seeded_{seed}")
    truth = seeded_muscle(seed)
    true_file = save_muscle(root / "true.json", truth, name=f"seeded muscle {seed}")
    log = root / "rig.csv"
    assert main(["excite", "--out", str(log), "--plant", str(true_file), "--duration", "30"]) == 0
    assert main(["identify", str(log), "--out", str(root / "fit")]) == 0
    return seed, truth, root, root / "fit" / "muscle.json"


def _true_rms_mm(kind: str, gains_path, truth) -> tuple[float, bool]:
    """The tuned gains (with the identified model) on the true muscle: sine RMS [mm] and safety stop."""
    from controllers.presets import make_controller
    from pm_mujoco.design.gains_file import load_gains
    from pm_mujoco.sim.rollout import run_closed_loop

    tuned = load_gains(gains_path)
    controller = make_controller(kind, model=tuned.model, gains=tuned.gains, control_rate_hz=tuned.control_rate_hz)
    trajectory = run_closed_loop(
        controller,
        Sine(),
        PlantConfig(muscle=truth),
        control_rate_hz=tuned.control_rate_hz,
        on_divergence="return",
    )
    return trajectory.metrics().rms_mm, bool(trajectory.diverged)


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_a_seeded_muscle_identified_then_designed_tracks_on_the_true_muscle(identified, kind, capsys):
    seed, truth, root, fit = identified
    fitted = json.loads(fit.read_text())
    assert set(fitted["ci95_relative"]) == {"F0", "F1", "K0", "K1", "B0", "B1"}
    out = root / f"tune_{kind}"
    code = main(["tune", "--controller", kind, "--model", str(fit), "--no-progress", "--out", str(out)])
    summary = capsys.readouterr().out
    assert code == 0, summary
    doc = json.loads((out / "gains.json").read_text())
    assert doc["verdict"] == "meets the margin" and doc["tuning"]["method"].startswith("design")
    assert doc["tuning"]["box"]["source"] == "confidence intervals"
    assert min(doc["tuning"]["box"]["relative_half_width"].values()) >= 0.02
    rms, stopped = _true_rms_mm(kind, out / "gains.json", truth)
    print(f"seed {seed} {kind}: sine RMS on the true muscle {rms:.4f} mm (bound {RMS_BOUNDS_MM[kind]} mm)")
    assert not stopped
    assert rms <= RMS_BOUNDS_MM[kind]


#: The rig acceptance bound on the true muscle: the rig NDOBC's sine RMS over t >= 1 s [mm].
RIG_NDOBC_BOUND_MM = 0.15


@pytest.mark.parametrize("kind", ["ndobc", "pid"])
def test_a_seeded_muscle_designed_for_the_rig_meets_the_margin_and_tracks_on_the_true_muscle(identified, kind):
    """``tune --rig --friction-comp`` (the rig design, pm_mujoco.design.rig_design, with the friction the
    identification measured in the controller's model) on the identified model: exit 0, and on the TRUE
    muscle on the rig no safety stop; the rig NDOBC within RIG_NDOBC_BOUND_MM. (Without the friction
    model the rig NDOBC of seed 1 gave 0.1500 mm: the rig's Coulomb friction is its largest error.)"""
    from controllers.presets import make_controller
    from pm_mujoco.core.rig_profile import RIG
    from pm_mujoco.design.gains_file import load_gains
    from pm_mujoco.sim.rollout import run_closed_loop

    seed, truth, root, fit = identified
    out = root / f"tune_rig_{kind}"
    argv = ["tune", "--rig", "--friction-comp", "--controller", kind, "--model", str(fit), "--no-progress"]
    assert main([*argv, "--out", str(out)]) == 0
    tuned = load_gains(out / "gains.json")
    assert tuned.friction is not None and tuned.friction.coulomb_n == json.loads(fit.read_text())["coulomb_n"]
    controller = make_controller(
        kind, preset="rig", rig=RIG, model=tuned.model, gains=tuned.gains, friction=tuned.friction
    )
    run = run_closed_loop(controller, Sine(), PlantConfig(muscle=truth), rig=RIG, on_divergence="return")
    rms = run.metrics().rms_mm
    print(f"seed {seed} rig {kind}: sine RMS on the true muscle {rms:.4f} mm")
    assert not run.diverged
    if kind == "ndobc":
        assert rms <= RIG_NDOBC_BOUND_MM


def test_the_seeded_muscles_are_reproducible_and_within_20_percent_of_set_c():
    from pm_mujoco.core.errors import ParameterError
    from pm_mujoco.core.params import COEFFICIENT_NAMES, muscle_set

    c = muscle_set("C")
    factors = [[getattr(seeded_muscle(seed), n) / getattr(c, n) for n in COEFFICIENT_NAMES] for seed in SEEDS]
    assert all(0.8 <= f <= 1.2 for row in factors for f in row)
    assert max(abs(f - 1.0) for row in factors for f in row) > 0.15  # far from C on some coefficient
    assert seeded_muscle(SEEDS[0]) == seeded_muscle(SEEDS[0]) and seeded_muscle(1) != seeded_muscle(2)
    with pytest.raises(ParameterError, match="seed"):
        seeded_muscle(-1)
    with pytest.raises(ParameterError, match="spread"):
        seeded_muscle(1, spread=0.6)
