"""Tests of pm_mujoco.core.references against independently computed values.

Derivative checks use central finite differences with step ``H = 1e-6 s``: ``xrd`` is
compared to the difference quotient of ``xr`` and ``xrdd`` to that of ``xrd``, with an
absolute tolerance ``FD_ATOL = 1e-7`` (m/s, m/s^2). At these amplitudes (<= 15 mm) and
frequencies (<= 2 Hz) truncation (~h^2 A w^3 / 6 < 1e-11) and round-off (~eps |x| / h < 1e-10)
are both far below it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from pm_mujoco.core.references import (
    REFERENCE_BAND_M,
    REFERENCES,
    Chirp,
    MultiStep,
    Reference,
    Sine,
    Square,
    Step,
    make_reference,
)

H = 1e-6
FD_ATOL = 1e-7


def _fd_check(ref: Reference, times) -> None:
    for t in times:
        _, xrd, xrdd = ref(t)
        xp, xdp, _ = ref(t + H)
        xm, xdm, _ = ref(t - H)
        assert xrd == pytest.approx((xp - xm) / (2 * H), abs=FD_ATOL), f"xrd at t={t}"
        assert xrdd == pytest.approx((xdp - xdm) / (2 * H), abs=FD_ATOL), f"xrdd at t={t}"


ALL_DEFAULTS = [Step(), Sine(), Square(), MultiStep(), Chirp()]


def test_band_is_slider_range_minus_2mm():
    assert REFERENCE_BAND_M == pytest.approx((-0.008, 0.048), abs=1e-15)


def test_registry_names_and_classes():
    assert set(REFERENCES) == {"step", "sine", "square", "multistep", "chirp"}
    for name, cls in REFERENCES.items():
        assert cls.name == name
        assert isinstance(make_reference(name), cls)


def test_make_reference_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match=r"`name`.*'ramp'.*step, sine, square, multistep, chirp"):
        make_reference("ramp")


def test_make_reference_unknown_parameter():
    with pytest.raises(ValueError, match=r"`omega_hz`.*accepted: amplitude_m, omega_rad_s"):
        make_reference("sine", omega_hz=1.0)


def test_make_reference_passes_kwargs_and_to_dict_roundtrips():
    ref = make_reference("sine", amplitude_m=0.01, omega_rad_s=2.0)
    assert ref == Sine(amplitude_m=0.01, omega_rad_s=2.0)
    for r in [*ALL_DEFAULTS, ref]:
        d = json.loads(json.dumps(r.to_dict()))
        assert make_reference(**d) == r


@pytest.mark.parametrize("ref", ALL_DEFAULTS, ids=lambda r: r.name)
def test_call_returns_plain_floats(ref):
    out = ref(0.37)
    assert len(out) == 3
    assert all(type(v) is float for v in out)


@pytest.mark.parametrize("ref", ALL_DEFAULTS, ids=lambda r: r.name)
def test_call_rejects_nonfinite_time(ref):
    with pytest.raises(ValueError, match="t_s"):
        ref(math.nan)
    with pytest.raises(ValueError, match="t_s"):
        ref.sample(np.array([0.0, math.inf]))


@pytest.mark.parametrize("ref", ALL_DEFAULTS, ids=lambda r: r.name)
def test_sample_matches_call(ref):
    # Grid crossing every breakpoint of the defaults (0, 2, 2.5, 4, 10 s), negative times too.
    t = np.concatenate([np.arange(-3.0, 14.0, 0.01), [0.0, 2.0, 2.5, 4.0, 5.0, 10.0, -2.0, -4.0]])
    xs, xds, xdds = ref.sample(t)
    expected = np.array([ref(float(ti)) for ti in t])
    assert xs.shape == xds.shape == xdds.shape == t.shape
    if isinstance(ref, (Step, Square, MultiStep)):
        np.testing.assert_array_equal(xs, expected[:, 0])
        np.testing.assert_array_equal(xds, expected[:, 1])
        np.testing.assert_array_equal(xdds, expected[:, 2])
    else:  # numpy and math sin/cos may differ in the last bit
        np.testing.assert_allclose(xs, expected[:, 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(xds, expected[:, 1], rtol=0, atol=1e-14)
        np.testing.assert_allclose(xdds, expected[:, 2], rtol=0, atol=1e-13)


def test_sample_keeps_shape_of_2d_and_scalar_input():
    xr, _, _ = Sine().sample(np.zeros((2, 3)))
    assert xr.shape == (2, 3)
    xr0, _, _ = Chirp().sample(1.5)
    assert xr0.shape == ()
    assert float(xr0) == pytest.approx(Chirp()(1.5)[0], abs=1e-15)


@pytest.mark.parametrize("ref", ALL_DEFAULTS, ids=lambda r: r.name)
def test_bounds_contain_and_are_reached_by_samples(ref):
    lo, hi = ref.bounds_m()
    xr, _, _ = ref.sample(np.linspace(-5.0, 30.0, 350001))
    assert xr.min() >= lo - 1e-15
    assert xr.max() <= hi + 1e-15
    assert xr.min() == pytest.approx(lo, abs=1e-7)
    assert xr.max() == pytest.approx(hi, abs=1e-7)
    assert REFERENCE_BAND_M[0] <= lo <= hi <= REFERENCE_BAND_M[1]


# -- Step -------------------------------------------------------------------------------


def test_step_values():
    ref = Step(amplitude_m=0.01, t_step_s=1.0, initial_m=0.005)
    assert ref(0.999) == (0.005, 0.0, 0.0)
    assert ref(1.0) == (0.015, 0.0, 0.0)  # the step time belongs to the new level
    assert ref(-5.0) == (0.005, 0.0, 0.0)
    assert ref(1e3) == (0.015, 0.0, 0.0)
    assert ref.final_m == 0.015
    assert ref.bounds_m() == (0.005, 0.015)


def test_step_seed_default_and_describe():
    ref = Step()
    assert ref(0.0) == (0.015, 0.0, 0.0)
    assert ref(-0.01)[0] == 0.0
    assert ref.describe() == "step 15 mm at t=0 s"
    assert Step(0.01, 1.0, 0.005).describe() == "step 5 -> 15 mm at t=1 s"


def test_step_down_allowed():
    ref = Step(amplitude_m=-0.01, initial_m=0.02)
    assert ref(0.0)[0] == pytest.approx(0.01)
    assert ref.bounds_m() == pytest.approx((0.01, 0.02))


def test_step_band_edges_accepted():
    ref = Step(amplitude_m=0.056, initial_m=-0.008)
    assert ref.bounds_m() == pytest.approx((-0.008, 0.048))


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"amplitude_m": 0.04, "initial_m": 0.01}, "initial_m.*amplitude_m"),  # 50 mm > 48 mm
        ({"amplitude_m": -0.01}, "amplitude_m"),  # -10 mm < -8 mm
        ({"amplitude_m": 0.1}, "amplitude_m"),
        ({"initial_m": 0.049}, "initial_m"),
        ({"t_step_s": -1.0}, "t_step_s"),
        ({"t_step_s": math.nan}, "t_step_s"),
        ({"amplitude_m": "big"}, "amplitude_m"),
    ],
)
def test_step_validation(kwargs, param):
    with pytest.raises(ValueError, match=param):
        Step(**kwargs)


def test_band_error_message_names_value_and_range():
    with pytest.raises(ValueError) as info:
        Sine(amplitude_m=0.02, offset_m=0.04)
    msg = str(info.value)
    assert "`offset_m`" in msg and "`amplitude_m`" in msg
    assert "offset_m=0.04" in msg and "amplitude_m=0.02" in msg
    assert "[-0.008, 0.048]" in msg


# -- Sine -------------------------------------------------------------------------------


def test_sine_seed_default_values():
    ref = Sine()
    for t in (0.0, 0.3, 1.7, 9.99, -2.0):
        xr, xrd, xrdd = ref(t)
        assert xr == pytest.approx(0.015 * math.sin(3 * t) + 0.015, abs=1e-15)
        assert xrd == pytest.approx(0.045 * math.cos(3 * t), abs=1e-15)
        assert xrdd == pytest.approx(-0.135 * math.sin(3 * t), abs=1e-15)
    assert ref.bounds_m() == (0.0, 0.03)
    assert "sine 15 mm at 3 rad/s" in ref.describe()


def test_sine_phase():
    ref = Sine(amplitude_m=0.01, omega_rad_s=2.0, offset_m=0.02, phase_rad=math.pi / 2)
    assert ref(0.0)[0] == pytest.approx(0.03, abs=1e-15)
    assert ref(0.0)[1] == pytest.approx(0.0, abs=1e-15)


def test_sine_derivatives_fd():
    _fd_check(Sine(), [-1.3, 0.0, 0.2, 0.77, 3.1, 9.5])
    _fd_check(Sine(amplitude_m=0.005, omega_rad_s=12.0, offset_m=0.02, phase_rad=1.0), [0.0, 0.123, 4.4])


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"omega_rad_s": 0.0}, "omega_rad_s"),
        ({"omega_rad_s": 100.5}, "omega_rad_s"),
        ({"omega_rad_s": math.inf}, "omega_rad_s"),
        ({"amplitude_m": -0.001}, "amplitude_m"),
        ({"offset_m": 0.04}, "offset_m"),  # 40 + 15 mm > 48 mm
        ({"offset_m": 0.005}, "offset_m"),  # 5 - 15 mm < -8 mm
        ({"phase_rad": 7.0}, "phase_rad"),
    ],
)
def test_sine_validation(kwargs, param):
    with pytest.raises(ValueError, match=param):
        Sine(**kwargs)


def test_sine_band_edge_accepted():
    assert Sine(amplitude_m=0.028, offset_m=0.020).bounds_m() == pytest.approx((-0.008, 0.048))


# -- Square -----------------------------------------------------------------------------


def test_square_values():
    ref = Square()  # +-10 mm about 15 mm, period 4 s
    assert ref(0.0) == (0.025, 0.0, 0.0)
    assert ref(1.99) == (0.025, 0.0, 0.0)
    assert ref(2.0) == pytest.approx((0.005, 0.0, 0.0), abs=1e-15)
    assert ref(3.99)[0] == pytest.approx(0.005, abs=1e-15)
    assert ref(4.0)[0] == 0.025
    assert ref(-1.0)[0] == pytest.approx(0.005, abs=1e-15)  # [-2, 0) is the low half of period [-4, 0)
    assert ref(-3.0)[0] == 0.025
    assert ref.bounds_m() == pytest.approx((0.005, 0.025), abs=1e-15)
    _fd_check(ref, [0.5, 1.0, 3.0, -1.0])


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"period_s": 0.0}, "period_s"),
        ({"period_s": 0.019}, "period_s"),  # > 50 Hz
        ({"amplitude_m": 0.03}, "amplitude_m"),
        ({"offset_m": 0.045}, "offset_m"),
    ],
)
def test_square_validation(kwargs, param):
    with pytest.raises(ValueError, match=param):
        Square(**kwargs)


# -- MultiStep --------------------------------------------------------------------------


def test_multistep_values():
    ref = MultiStep()  # 5, 15, 25, 10 mm, 2.5 s each
    expected = {
        -1.0: 0.005,
        0.0: 0.005,
        2.49: 0.005,
        2.5: 0.015,
        5.0: 0.025,
        7.4: 0.025,
        7.5: 0.010,
        100.0: 0.010,
    }
    for t, level in expected.items():
        assert ref(t) == (level, 0.0, 0.0), t
    assert ref.bounds_m() == (0.005, 0.025)
    _fd_check(ref, [1.0, 3.0, 6.0, 20.0])
    assert ref.describe() == "multistep 5, 15, 25, 10 mm, 2.5 s each"


def test_multistep_accepts_list_and_single_level():
    ref = MultiStep(levels_m=[0.01, 0.02], dwell_s=1.0)
    assert ref.levels_m == (0.01, 0.02)
    one = MultiStep(levels_m=(0.012,))
    assert one(0.0)[0] == one(50.0)[0] == 0.012


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"levels_m": ()}, "levels_m"),
        ({"levels_m": (0.005, 0.06)}, r"levels_m\[1\]"),
        ({"levels_m": (math.nan,)}, r"levels_m\[0\]"),
        ({"levels_m": "0.01"}, "levels_m"),
        ({"dwell_s": 0.0}, "dwell_s"),
        ({"dwell_s": math.nan}, "dwell_s"),
    ],
)
def test_multistep_validation(kwargs, param):
    with pytest.raises(ValueError, match=param):
        MultiStep(**kwargs)


# -- Chirp ------------------------------------------------------------------------------


def _chirp_closed_form(t, a, off, f0, f1, T):
    return off + a * np.sin(2 * np.pi * (f0 * t + (f1 - f0) * t**2 / (2 * T)))


def test_chirp_matches_closed_form_during_sweep():
    ref = Chirp()
    t = np.linspace(0.0, 10.0, 1001)
    expected = _chirp_closed_form(t, 0.01, 0.015, 0.1, 2.0, 10.0)
    np.testing.assert_allclose(ref.sample(t)[0], expected, rtol=0, atol=1e-14)


def test_chirp_instantaneous_frequency_at_ends():
    a, f0, f1, T = 0.01, 0.1, 2.0, 10.0
    ref = Chirp(amplitude_m=a, f0_hz=f0, f1_hz=f1, duration_s=T)
    # phi(0) = 0, so cos(phi) = 1 and xrd(0) = A * 2 pi f0.
    assert ref(0.0)[1] / (2 * math.pi * a) == pytest.approx(f0, rel=1e-12)
    # phi(T) = pi T (f0 + f1) = 21 pi, so cos(phi) = -1 and xrd(T) = -A * 2 pi f1.
    assert -ref(T)[1] / (2 * math.pi * a) == pytest.approx(f1, rel=1e-12)
    assert ref.instantaneous_frequency_hz(0.0) == f0
    assert ref.instantaneous_frequency_hz(T) == f1
    assert ref.instantaneous_frequency_hz(T / 2) == pytest.approx((f0 + f1) / 2)
    assert ref.instantaneous_frequency_hz(-1.0) == f0
    assert ref.instantaneous_frequency_hz(T + 5) == f1


def _zero_crossings(ref, t0, t1, n=200001):
    t = np.linspace(t0, t1, n)
    y = ref.sample(t)[0] - ref.offset_m
    idx = np.flatnonzero(np.sign(y[:-1]) != np.sign(y[1:]))
    return np.array([brentq(lambda s: ref(s)[0] - ref.offset_m, t[i], t[i + 1], xtol=1e-14) for i in idx])


def test_chirp_frequency_from_zero_crossings():
    ref = Chirp()
    # After T the frequency is f1 = 2 Hz: zero crossings every 1/(2 f1) = 0.25 s.
    zc = _zero_crossings(ref, 10.05, 14.0)
    np.testing.assert_allclose(np.diff(zc), 0.25, atol=1e-9)
    # First crossing after t = 0 is at phi = pi: f0 t + (f1 - f0) t^2 / (2 T) = 1/2.
    k = (2.0 - 0.1) / 10.0
    t_first = (-0.1 + math.sqrt(0.1**2 + 2 * k * 0.5)) / k
    assert _zero_crossings(ref, 0.01, t_first + 0.2)[0] == pytest.approx(t_first, abs=1e-9)
    # Before 0 the frequency is f0 = 0.1 Hz: crossings at t = -5 s, -10 s.
    np.testing.assert_allclose(_zero_crossings(ref, -12.0, -0.5), [-10.0, -5.0], atol=1e-9)


def test_chirp_continuous_at_ends():
    ref = Chirp()
    for t_edge in (0.0, 10.0):
        d = 1e-9
        lo, mid, hi = ref(t_edge - d), ref(t_edge), ref(t_edge + d)
        # xr is C1: the jump across the edge is just the slope times 2d (to O(d^2)).
        assert hi[0] - lo[0] == pytest.approx(2 * d * mid[1], abs=1e-15)
        assert lo[1] == pytest.approx(hi[1], abs=1e-8)


def test_chirp_derivatives_fd():
    _fd_check(Chirp(), [-3.0, 0.5, 2.0, 5.55, 9.9, 10.5, 13.0])
    _fd_check(Chirp(f0_hz=2.0, f1_hz=0.5, duration_s=4.0), [1.0, 3.0, 6.0])  # down-sweep


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"f0_hz": 0.0}, "f0_hz"),
        ({"f1_hz": 60.0}, "f1_hz"),
        ({"f1_hz": -1.0}, "f1_hz"),
        ({"duration_s": 0.0}, "duration_s"),
        ({"duration_s": math.inf}, "duration_s"),
        ({"amplitude_m": -0.01}, "amplitude_m"),
        ({"amplitude_m": 0.025}, "amplitude_m"),  # 15 + 25 mm ok, 15 - 25 mm < -8 mm
    ],
)
def test_chirp_validation(kwargs, param):
    with pytest.raises(ValueError, match=param):
        Chirp(**kwargs)


def test_describe_one_line():
    for ref in ALL_DEFAULTS:
        text = ref.describe()
        assert text.startswith(ref.name + " ")
        assert "\n" not in text
    assert Chirp().describe() == "chirp 10 mm about 15 mm, 0.1 -> 2 Hz over 10 s"
    assert Square().describe() == "square +-10 mm about 15 mm, period 4 s"


def test_references_are_frozen():
    with pytest.raises(AttributeError):
        Sine().amplitude_m = 0.02  # type: ignore[misc]
