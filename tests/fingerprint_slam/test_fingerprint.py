"""Fingerprints of places: construction, string form, rotations, bad input (thesis §3.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import DomainError
from fingerprint_slam import Feature, Fingerprint
from fingerprint_slam.fingerprint import (
    HUE_LETTERS,
    SYMBOLS,
    extraction_uncertainty,
    hue_letter_angle,
    wrap_angle,
)

THESIS = "cIfvnvcvfnvvncvnncvBnvBccE"  # Fig. 3.17
TWENTY = math.radians(20.0)


def deg(x: float) -> float:
    return math.radians(x)


def circular_gaps(fp: Fingerprint) -> np.ndarray:
    """The empty arcs between successive features, in radians, wrap-around included."""
    a = fp.angles
    return np.diff(np.append(a, a[0] + 2 * math.pi))


# --- Feature and angles --------------------------------------------------------------


@given(st.floats(-1e3, 1e3, allow_nan=False))
def test_wrap_angle_lands_in_half_open_interval_and_keeps_the_direction(x):
    w = wrap_angle(x)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(x), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(x), abs_tol=1e-9)


def test_wrap_angle_edges():
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(-1e-17 - math.pi) < math.pi  # rounds to 2π inside the modulo


def test_feature_angle_outside_range_is_normalised_not_refused():
    f = Feature("c", 4.0, 0.8, "laser")
    assert math.isclose(f.angle, 4.0 - 2 * math.pi)
    assert Feature("v", 3 * math.pi, 1.0, "camera").angle == pytest.approx(-math.pi)


@pytest.mark.parametrize("u", [-0.01, 1.2, float("nan")])
def test_feature_uncertainty_outside_unit_interval_is_refused_naming_the_feature(u):
    with pytest.raises(DomainError, match=r"feature 'c' at 0\.5000 rad: uncertainty"):
        Feature("c", 0.5, u, "laser")


def test_feature_unknown_symbol_and_sensor_are_refused():
    with pytest.raises(DomainError, match=r"'x'.*unknown symbol"):
        Feature("x", 0.0)
    with pytest.raises(DomainError, match="sensor 'sonar'"):
        Feature("c", 0.0, 1.0, "sonar")
    with pytest.raises(DomainError, match="not finite"):
        Feature("c", float("inf"))


def test_hue_letters_sit_every_22_5_degrees():
    assert hue_letter_angle("A") == 0.0
    assert hue_letter_angle("E") == pytest.approx(deg(90.0))
    assert hue_letter_angle("P") == pytest.approx(deg(337.5))
    with pytest.raises(ValueError, match="'Q'"):
        hue_letter_angle("Q")


def test_extraction_uncertainty_eq_3_6_3_7():
    assert extraction_uncertainty(1.0, 2.0, 4.0) == 0.6
    assert extraction_uncertainty(5.0, 2.0, 4.0) == 0.99
    assert extraction_uncertainty(3.0, 2.0, 4.0) == pytest.approx(0.6 + 0.5 * 0.39)
    with pytest.raises(DomainError, match="high"):
        extraction_uncertainty(3.0, 4.0, 4.0)


# --- string form ---------------------------------------------------------------------


def test_thesis_string_round_trips_with_evenly_spaced_certain_features():
    fp = Fingerprint.from_string(THESIS)
    assert str(fp) == THESIS and fp.symbols == THESIS and len(fp) == 26
    np.testing.assert_allclose(fp.angles, -math.pi + 2 * math.pi * np.arange(26) / 26)
    assert np.all(fp.uncertainties == 1.0)
    assert fp.sensors[:3] == ("laser", "camera", "both")
    assert fp.sensors[THESIS.index("n")] == "none"


def test_from_string_errors_name_the_position():
    with pytest.raises(DomainError, match="unknown symbol 'x' at position 2"):
        Fingerprint.from_string("cvxA")
    with pytest.raises(DomainError, match="empty"):
        Fingerprint.from_string("")
    with pytest.raises(DomainError, match=r"position 1: feature 'v'.*uncertainty 2"):
        Fingerprint.from_string("cv", uncertainties=[1.0, 2.0])
    with pytest.raises(DomainError, match="1 sensors for 2 symbols"):
        Fingerprint.from_string("cv", sensors=["laser"])


def test_empty_fingerprint_is_refused():
    with pytest.raises(DomainError, match="empty"):
        Fingerprint(())
    with pytest.raises(DomainError, match="no features"):
        Fingerprint.from_features([])
    with pytest.raises(DomainError, match="not a Feature"):
        Fingerprint(("c",))


def test_fingerprint_is_an_immutable_hashable_value():
    a, b = Fingerprint.from_string("cvA"), Fingerprint.from_string("cvA")
    assert a == b and hash(a) == hash(b)
    with pytest.raises(AttributeError):
        a.features = ()


# --- generation from extracted features (§3.4.3) ------------------------------------


def test_corner_and_edge_within_tolerance_become_f_with_mean_uncertainty():
    feats = [
        Feature("c", deg(10.0), 0.8, "laser"),
        Feature("v", deg(12.0), 0.6, "camera"),
        Feature("c", deg(15.0), 0.9, "laser"),  # 3° from the edge, but the edge is taken
        Feature("A", deg(25.0), 0.7, "camera"),
    ]
    fp = Fingerprint.from_features(feats, f_tolerance=deg(3.0))
    assert str(fp).replace("n", "") == "fcA"
    (f,) = [f for f in fp.features if f.symbol == "f"]
    assert f.symbol == "f" and f.sensor == "both"
    assert f.angle == pytest.approx(deg(11.0))
    assert f.uncertainty == pytest.approx(0.7)


def test_f_fusion_takes_the_closest_pair_first_whatever_the_order():
    feats = [
        Feature("v", deg(1.0), 1.0, "camera"),
        Feature("c", deg(0.0), 1.0, "laser"),
        Feature("v", deg(-0.5), 1.0, "camera"),
    ]
    for order in (feats, feats[::-1]):
        fp = Fingerprint.from_features(order, f_tolerance=deg(3.0))
        fs = [f for f in fp.features if f.symbol != "n"]
        assert [f.symbol for f in fs] == ["f", "v"]
        assert fs[0].angle == pytest.approx(deg(-0.25))


def test_f_fusion_works_across_the_minus_pi_seam():
    feats = [Feature("c", deg(179.0), 1.0, "laser"), Feature("v", deg(-179.5), 1.0, "camera")]
    fp = Fingerprint.from_features(feats, f_tolerance=deg(3.0))
    (f,) = [f for f in fp.features if f.symbol == "f"]
    assert abs(wrap_angle(f.angle - deg(179.75))) < 1e-12


def test_empty_space_insertion_counts_and_uncertainty():
    angles = [0.0, 30.0, 100.0, 200.0, 300.0]  # arcs 30, 70, 100, 100, 60 degrees
    feats = [Feature("c", deg(a), 0.9, "laser") for a in angles]
    fp = Fingerprint.from_features(feats)
    # sorted from −π: −160° (200°), −60° (300°), 0°, 30°, 100°, ceil(W / 20°) − 1 n per
    # arc; the last arc's n at 180° wraps to −π and comes first
    assert str(fp) == "ncnnnncnncncnnncnnn"
    spaces = [f for f in fp.features if f.symbol == "n"]
    assert len(spaces) == 14
    assert all(f.sensor == "none" for f in spaces)
    # the 30° arc: 0.6 · 30/20 = 0.9; wider arcs are capped at 0.99
    (n30,) = [f for f in spaces if deg(0.0) < f.angle < deg(30.0)]
    assert n30.angle == pytest.approx(deg(15.0))
    assert n30.uncertainty == pytest.approx(0.9)
    assert max(f.uncertainty for f in spaces) == 0.99
    assert circular_gaps(fp).max() <= TWENTY + 1e-12


def test_a_single_feature_fills_the_circle_with_empty_space():
    fp = Fingerprint.from_features([Feature("A", 1.0, 0.7, "camera")])
    assert str(fp).count("n") == 17 and str(fp).count("A") == 1
    assert circular_gaps(fp).max() == pytest.approx(TWENTY)


def test_from_features_refuses_bad_parameters():
    f = [Feature("c", 0.0)]
    with pytest.raises(DomainError, match="gap"):
        Fingerprint.from_features(f, gap=0.0)
    with pytest.raises(DomainError, match="f_tolerance"):
        Fingerprint.from_features(f, f_tolerance=-1.0)


features_strategy = st.lists(
    st.builds(
        Feature,
        st.sampled_from(("c", "v", *HUE_LETTERS)),
        st.floats(-4.0, 4.0, allow_nan=False),
        st.floats(0.0, 1.0),
        st.sampled_from(("laser", "camera")),
    ),
    min_size=1,
    max_size=25,
)


@settings(max_examples=150, deadline=None)
@given(features_strategy)
def test_generated_fingerprints_are_sorted_and_leave_no_wide_gap(feats):
    fp = Fingerprint.from_features(feats)
    angles = fp.angles
    assert np.all(np.diff(angles) >= 0.0)
    assert np.all((-math.pi <= angles) & (angles < math.pi))
    assert circular_gaps(fp).max() <= TWENTY + 1e-9
    s = str(fp)
    # every f replaces one corner and one edge; nothing else is lost or added
    assert s.count("f") + s.count("c") == sum(f.symbol == "c" for f in feats)
    assert s.count("f") + s.count("v") == sum(f.symbol == "v" for f in feats)
    assert sum(ch in HUE_LETTERS for ch in s) == sum(f.symbol in HUE_LETTERS for f in feats)
    assert np.all((fp.uncertainties >= 0.0) & (fp.uncertainties <= 1.0))


# --- rotations -----------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(
    st.text(alphabet="".join(SYMBOLS), min_size=1, max_size=30),
    st.floats(-10.0, 10.0, allow_nan=False),
)
def test_rotate_is_a_circular_shift_of_the_string_and_turns_every_bearing(text, angle):
    fp = Fingerprint.from_string(text)
    turned = fp.rotate(angle)
    assert str(turned) in text + text and len(turned) == len(fp)
    expected = sorted((wrap_angle(f.angle + angle), f.symbol) for f in fp.features)
    assert [(f.angle, f.symbol) for f in turned.features] == expected
    assert fp.rotate(0.0) == fp


def test_roll_starts_the_string_at_the_given_feature():
    fp = Fingerprint.from_string("cvfnA")
    assert str(fp.roll(2)) == "fnAcv"
    assert str(fp.roll(-1)) == "Acvfn"
    assert fp.roll(5) == fp
    assert fp.roll(2).angles[0] == fp.angles[2]


def test_fingerprint_displays_as_coloured_cells_in_a_notebook():
    fp = Fingerprint.from_string("cIfvn", uncertainties=[1.0, 0.6, 0.9, 0.7, 0.99])
    html = fp._repr_html_()
    assert html.count("<span") == 5
    assert "Fingerprint (5 features)" in html
    assert "u = 0.60" in html


# --- from_string on bad input (issue 15): every failure is a DomainError --------------------


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        (10**400, "uncertainty must be a finite number, got <integer of about 401 digits>"),
        (10**5000, "<integer of about 5001 digits>"),
        (float("nan"), "uncertainty nan is not finite"),
        (float("inf"), "uncertainty inf is not finite"),
        (-1, "uncertainty -1 is outside [0, 1]"),
        (1e308, "is outside [0, 1]"),
        ("0.5", "uncertainty must be a finite number, got '0.5'"),
        (None, "got None"),
        ([0.5], "got [0.5]"),
        (True, "got True"),
    ],
    ids=["1e400-int", "1e5000-int", "nan", "inf", "-1", "1e308", "str", "None", "list", "bool"],
)
def test_from_string_refuses_bad_uncertainties_naming_the_position(value, fragment):
    uncertainties = [0.9, value, 0.8]
    with pytest.raises(DomainError) as err:
        Fingerprint.from_string("cvn", uncertainties=uncertainties)
    assert "fingerprint string 'cvn', position 1" in str(err.value)
    assert fragment in str(err.value), str(err.value)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"text": None}, "fingerprint string must be a str, got NoneType"),
        ({"text": b"cvn"}, "must be a str, got bytes"),
        ({"text": 12}, "must be a str, got int"),
        ({"text": "cv", "uncertainties": 0.5}, "uncertainties must be a sequence"),
        ({"text": "cv", "uncertainties": "0.5"}, "uncertainties must be a sequence"),
        ({"text": "cv", "sensors": "lc"}, "sensors must be a sequence"),
        ({"text": "cv", "sensors": ["laser", ["camera"]]}, "position 1: feature 'v'"),
        ({"text": "cv", "sensors": ["laser", None]}, "sensor None is not one of"),
        ({"text": "c\udcffv"}, "unknown symbol '\\udcff' at position 1"),
        ({"text": "c" * 5000}, "5000 symbols, above the limit of 4096 (MAX_FEATURES)"),
    ],
)
def test_from_string_refuses_bad_arguments_with_a_domain_error(kwargs, fragment):
    text = kwargs.pop("text")
    with pytest.raises(DomainError) as err:
        Fingerprint.from_string(text, **kwargs)
    assert fragment in str(err.value), str(err.value)


def test_feature_refuses_overflowing_and_non_numeric_angles():
    with pytest.raises(DomainError, match="angle must be a finite number, got <integer of"):
        Feature("c", 10**400)
    with pytest.raises(DomainError, match="angle must be a finite number, got 'north'"):
        Feature("c", "north")
    with pytest.raises(DomainError, match="unknown symbol"):
        Feature(["c"], 0.0)
    assert Feature("c", np.float32(0.5), np.float64(0.7)).uncertainty == pytest.approx(0.7)
