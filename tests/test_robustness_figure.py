"""The stability map's figure (mesg.robustness_figure): what each marker is, where the
design's nominal set lies, and a colour scale of round ticks that runs negative only
when some point is unstable. Synthetic maps (no loop is evaluated): the figure draws
whatever damping it is given."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesg.errors import ConfigurationError
from mesg.params import params_from_mapping
from mesg.robustness import StabilityMap
from mesg.robustness_figure import (
    NOMINAL_SET_LABEL,
    TRUE_PLANT_LABEL,
    colour_levels,
    contour_values,
    map_figure,
    reference_points,
    write_map_png,
)

# the tester's anisotropic 18,000 rpm rotor and the isotropic estimates designed from
PLANT = params_from_mapping({"rotor": {"spin_rpm": 18000.0, "Je": [1.00e-12, 1.06e-12]},
                             "electronics": {"Kv": [2.1e-9, 1.95e-9]}}, source="dir/g.toml")
NOMINAL = params_from_mapping({"rotor": {"spin_rpm": 18000.0, "Je": 1.03e-12},
                               "electronics": {"Kv": 2.0e-9}},
                              source="dir/g.toml + dir/nom18k.toml")


def _map(names=("true.spin_rpm", "true.Kv"), damping=None, spreads=(0.02, 0.2)) -> StabilityMap:
    """A 21 x 21 map over +-spreads, the damping a smooth ramp (by default the tester's
    stable 0.219...0.285) unless given."""
    factors = tuple(np.exp(np.linspace(math.log(1 - s), math.log(1 + s), 21))
                    for s in spreads)
    if damping is None:
        u, v = np.meshgrid(np.linspace(0, 1, 21), np.linspace(0, 1, 21))
        damping = 0.2192 + 0.0655 * (0.5 * u + 0.5 * v)
    return StabilityMap(tuple(names), factors, np.asarray(damping, float), "digital")


def _is_round(values: np.ndarray) -> bool:
    """Equally spaced multiples of a step 1, 2, 2.5 or 5 x 10^k (to 1e-9)."""
    steps = np.diff(values)
    step = float(steps[0])
    mantissa = step / 10.0 ** math.floor(math.log10(step))
    return (np.allclose(steps, step, rtol=1e-9)
            and any(math.isclose(mantissa, m, rel_tol=1e-9) for m in (1, 2, 2.5, 5))
            and np.allclose(values / step, np.round(values / step), atol=1e-9))


# --- the colour scale -----------------------------------------------------------------------


def test_a_stable_map_has_round_ticks_from_zero_and_no_negative_one():
    """The tester's map (0.219...0.285, all stable) gave ticks 0.2568, 0.0058, -0.0361 on a
    scale from -0.05: now from 0, in steps of 0.05, the levels in steps of 0.01."""
    damping = _map().damping
    levels, ticks = colour_levels(damping)
    np.testing.assert_allclose(ticks, [0.0, 0.05, 0.10, 0.15, 0.20, 0.25], atol=1e-12)
    assert levels[0] == 0.0 and np.all(levels >= 0.0) and np.all(ticks >= 0.0)
    assert levels[-1] >= damping.max() and _is_round(levels) and _is_round(ticks)
    assert np.diff(levels)[0] == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_allclose(contour_values(damping), [0.22, 0.24, 0.26, 0.28], atol=1e-12)


def test_an_unstable_map_has_a_negative_scale_with_zero_on_it():
    damping = np.linspace(-0.027, 0.0468, 441).reshape(21, 21)
    levels, ticks = colour_levels(damping)
    assert levels[0] <= -0.027 < 0.0468 <= levels[-1]
    assert levels[0] == pytest.approx(-0.03, abs=1e-12)
    assert ticks.min() < 0.0 and 0.0 in ticks and _is_round(ticks) and _is_round(levels)
    assert 0.0 not in contour_values(damping)  # the boundary has its own line


@pytest.mark.parametrize(("low", "high"), [(0.394, 0.418), (1e-4, 0.9), (-0.9, -0.2),
                                           (0.3, 0.3)])
def test_levels_cover_the_data_on_a_bounded_round_scale(low, high):
    damping = np.linspace(low, high, 25).reshape(5, 5)
    levels, ticks = colour_levels(damping)
    assert levels[0] <= min(low, 0.0) and levels[-1] >= max(high, 0.0)
    assert _is_round(levels) and _is_round(ticks) and len(levels) <= 61
    assert (ticks.min() < 0.0) == (low < 0.0)
    assert levels[0] <= ticks[0] and ticks[-1] <= levels[-1] and 0.0 in ticks


def test_a_damping_that_is_not_finite_is_refused():
    with pytest.raises(ConfigurationError, match="finite damping") as error:
        colour_levels(np.array([0.1, np.nan]))
    assert "\n" not in str(error.value)


# --- the markers ----------------------------------------------------------------------------


def test_the_origin_is_the_true_plant_and_the_nominal_set_lies_per_rotor_axis():
    """On true.spin_rpm x true.Kv: the origin is the true plant (g.toml); the design's
    nominal set (Kv 2.0e-9 against the plant's 2.1e-9, 1.95e-9, the same spin) lies at
    Kv -4.76 % for axis x and +2.56 % for axis y."""
    origin, axis_x, axis_y = reference_points(_map(), PLANT, NOMINAL)
    assert origin.label == f"{TRUE_PLANT_LABEL} (g.toml), zero error"
    assert (origin.x, origin.y, origin.on_map) == (0.0, 0.0, True)
    assert axis_x.label.startswith(f"{NOMINAL_SET_LABEL} (g.toml + nom18k.toml)")
    assert axis_x.label.endswith("rotor axis x") and axis_y.label.endswith("rotor axis y")
    assert axis_x.x == pytest.approx(0.0, abs=1e-9) and axis_y.x == pytest.approx(0.0, abs=1e-9)
    assert axis_x.y == pytest.approx(100 * (2.0 / 2.1 - 1), rel=1e-9)
    assert axis_y.y == pytest.approx(100 * (2.0 / 1.95 - 1), rel=1e-9)
    assert axis_x.on_map and axis_y.on_map


def test_on_a_map_of_estimates_the_origin_is_the_nominal_set():
    """On estimate.Je x estimate.Kv the origin is the designer's estimates; the point
    where they equal the true plant is at plant / nominal - 1."""
    result = _map(("estimate.Je", "estimate.Kv"), spreads=(0.05, 0.2))
    origin, axis_x, axis_y = reference_points(result, PLANT, NOMINAL)
    assert origin.label.startswith(f"{NOMINAL_SET_LABEL} (g.toml + nom18k.toml)")
    assert axis_x.label.startswith(f"estimates = {TRUE_PLANT_LABEL} (g.toml)")
    assert (axis_x.x, axis_x.y) == pytest.approx((100 * (1.00 / 1.03 - 1), 100 * (2.1 / 2.0 - 1)),
                                                 rel=1e-9)
    assert (axis_y.x, axis_y.y) == pytest.approx((100 * (1.06 / 1.03 - 1),
                                                  100 * (1.95 / 2.0 - 1)), rel=1e-9)


def test_one_point_for_an_isotropic_difference_and_one_marker_for_one_set():
    isotropic = params_from_mapping({"electronics": {"Kv": 2.0e-9}}, source="p.toml")
    believed = params_from_mapping({"electronics": {"Kv": 2.2e-9}}, source="n.toml")
    origin, nominal = reference_points(_map(), isotropic, believed)
    assert nominal.label == (f"{NOMINAL_SET_LABEL} (n.toml): its spin_rpm, Kv")
    assert (nominal.x, nominal.y) == pytest.approx((0.0, 10.0), abs=1e-9)
    (same,) = reference_points(_map(), isotropic, isotropic)
    assert same.label == f"{TRUE_PLANT_LABEL} (p.toml) = {NOMINAL_SET_LABEL} (p.toml)"
    (mixed,) = reference_points(_map(("true.Kv", "estimate.Kv")), isotropic, believed)
    assert mixed.label.startswith(f"{TRUE_PLANT_LABEL} (p.toml), estimates from")
    (bare,) = reference_points(_map())
    assert bare.label == "zero error" and (bare.x, bare.y) == (0.0, 0.0)


def test_a_nominal_set_off_the_map_is_named_but_not_drawn():
    isotropic = params_from_mapping({"electronics": {"Kv": 2.0e-9}}, source="p.toml")
    believed = params_from_mapping({"electronics": {"Kv": 3.0e-9}}, source="n.toml")
    _, nominal = reference_points(_map(), isotropic, believed)
    assert not nominal.on_map and nominal.label.endswith("(off the map, at +0 %, +50 %)")
    axes = map_figure(_map(), "t", isotropic, believed).axes[0]
    (line,) = [m for m in axes.get_lines() if m.get_label() == nominal.label]
    assert line.get_xdata().size == 0
    assert nominal.label in [t.get_text() for t in axes.get_legend().get_texts()]


def test_a_bad_map_dimension_is_refused():
    with pytest.raises(ConfigurationError, match="'truth.Kv'"):
        reference_points(_map(("truth.Kv", "true.Je")), PLANT, NOMINAL)


# --- the drawn figure -----------------------------------------------------------------------


def test_the_figure_labels_its_markers_and_its_scale():
    figure = map_figure(_map(), "g.toml + nom18k.toml, inner decoupler damped", PLANT,
                        NOMINAL)
    axes, bar = figure.axes
    points = reference_points(_map(), PLANT, NOMINAL)
    legend = [t.get_text() for t in axes.get_legend().get_texts()]
    assert legend == [p.label for p in points]
    drawn = {line.get_label(): (line.get_xdata(), line.get_ydata()) for line in axes.get_lines()}
    for point in points:
        x, y = drawn[point.label]
        np.testing.assert_allclose([x[0], y[0]], [point.x, point.y], rtol=1e-12)
    ticks = bar.get_yticks()
    np.testing.assert_allclose(ticks, [0.0, 0.05, 0.10, 0.15, 0.20, 0.25], atol=1e-12)
    labels = [t.get_text() for t in bar.get_yticklabels()]
    assert labels == ["0", "0.05", "0.1", "0.15", "0.2", "0.25"]
    assert "damping ratio" in bar.get_ylabel() and "unstable" in bar.get_ylabel()
    assert "every point stable" in axes.get_title() and "hatched" not in axes.get_title()
    assert all(c.hatches[0] is None for c in axes.collections)  # nothing hatched
    assert all(0.0 not in c.levels[1:-1] for c in axes.collections)  # no boundary line


def test_an_unstable_region_is_counted_hatched_and_bounded(tmp_path):
    u = np.linspace(-0.03, 0.05, 21)
    damping = np.tile(u, (21, 1))  # 8 of 21 columns at or below 0
    result = _map(damping=damping)
    figure = map_figure(result, "t", PLANT, PLANT)
    axes, bar = figure.axes
    assert f"{8 * 21} of 441 points unstable" in axes.get_title()
    labels = [t.get_text() for t in bar.get_yticklabels()]
    assert "0" in labels and any(t.startswith("−") for t in labels)
    sets = {(tuple(c.hatches), tuple(np.round(c.levels, 12))) for c in axes.collections}
    assert (("//",), (-0.03, 0.0)) in sets  # hatched from the scale's bottom up to 0
    assert ((None,), (0.0,)) in sets  # the boundary line
    path = tmp_path / "map.png"
    write_map_png(result, str(path), "t", plant=PLANT, nominal=PLANT)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
