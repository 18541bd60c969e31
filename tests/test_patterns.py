"""Scan patterns: counts, ray order, inclusive ends, no 360-degree duplicate, presets' angles, bad input."""

import numpy as np
import pytest

import raysensor as rs
from raysensor import patterns


def angles_of(directions):
    az = np.degrees(np.arctan2(directions[:, 1], directions[:, 0]))
    el = np.degrees(np.arcsin(directions[:, 2]))
    return az, el


def test_spinning_counts_order_and_angles():
    p = patterns.spinning(channels=5, vertical_fov=(-10, 30), horizontal_samples=8)
    assert len(p) == 40 and p.directions.shape == (40, 3) and p.origins.shape == (40, 3)
    np.testing.assert_allclose(np.linalg.norm(p.directions, axis=1), 1, atol=1e-15)
    # channel-major: ring constant along each row of the (channels, samples) image
    assert np.array_equal(p.ring.reshape(5, 8), np.repeat(np.arange(5), 8).reshape(5, 8))
    np.testing.assert_allclose(p.elevation.reshape(5, 8)[:, 0], [-10, 0, 10, 20, 30])  # both ends included
    np.testing.assert_allclose(p.azimuth[:8], -180 + 45 * np.arange(8))
    # the stored angles are the directions' angles
    az, el = angles_of(p.directions)
    np.testing.assert_allclose(el, p.elevation, atol=1e-12)
    np.testing.assert_allclose(np.cos(np.radians(az - p.azimuth)), 1, atol=1e-12)


def test_full_circle_has_no_duplicate_and_partial_fov_has_both_ends():
    full = patterns.spinning(1, (0, 0), 360)
    assert len(np.unique(np.round(full.directions, 9), axis=0)) == 360
    assert full.azimuth.min() == -180 and full.azimuth.max() == pytest.approx(179)
    part = patterns.spinning(1, (0, 0), 7, horizontal_fov=90)
    np.testing.assert_allclose(part.azimuth, np.linspace(-45, 45, 7))
    np.testing.assert_allclose(part.directions[[0, -1], 1], [-np.sqrt(0.5), np.sqrt(0.5)])


def test_explicit_elevations_keep_their_order():
    el = [3.0, -7.5, 0.25]
    p = patterns.spinning(elevations=el, horizontal_samples=4)
    np.testing.assert_allclose(p.elevation.reshape(3, 4)[:, 0], el)
    np.testing.assert_allclose(np.degrees(np.arcsin(p.directions[::4, 2])), el)
    assert np.array_equal(p.ring[::4], [0, 1, 2])


def test_presets_angles():
    v = patterns.vlp16()
    assert len(v) == 16 * 1800
    np.testing.assert_allclose(np.unique(v.elevation), np.arange(-15, 16, 2), atol=1e-12)
    h = patterns.hdl32e(horizontal_samples=10)
    el = np.unique(h.elevation)
    assert len(el) == 32
    np.testing.assert_allclose([el[0], el[1], el[-2], el[-1]], [-30.67, -29.33, 9.33, 10.67], atol=5e-3)
    np.testing.assert_allclose(np.diff(el), 4 / 3)
    for n in (64, 128):
        o = patterns.os1(n, horizontal_samples=16)
        assert len(o) == 16 * n
        np.testing.assert_allclose(np.unique(o.elevation)[[0, -1]], [-22.5, 22.5])


def test_grid_origins_and_order():
    g = patterns.grid(resolution=0.5, size=(2.0, 1.0))
    assert len(g) == 5 * 3
    # x-major, centred on the site, ends included
    np.testing.assert_allclose(g.origins[:3], [[-1, -0.5, 0], [-1, 0, 0], [-1, 0.5, 0]])
    np.testing.assert_allclose(g.origins[-1], [1, 0.5, 0])
    assert np.array_equal(g.ring, np.repeat(np.arange(5), 3))
    assert np.all(g.directions == [0, 0, -1]) and np.all(g.elevation == -90)


def test_custom_directions_are_normalised():
    p = patterns.as_pattern([[2, 0, 0], [0, 0, -3]])
    np.testing.assert_allclose(p.directions, [[1, 0, 0], [0, 0, -1]])
    np.testing.assert_allclose(p.elevation, [0, -90])
    assert patterns.as_pattern(p) is p


@pytest.mark.parametrize("call, err, words", [
    (lambda: patterns.spinning(channels=0), ValueError, "channels"),
    (lambda: patterns.spinning(channels=2.5), TypeError, "channels"),
    (lambda: patterns.spinning(horizontal_samples=0), ValueError, "horizontal_samples"),
    (lambda: patterns.spinning(vertical_fov=(10, -10)), ValueError, "vertical_fov"),
    (lambda: patterns.spinning(horizontal_fov=400), ValueError, "horizontal_fov"),
    (lambda: patterns.spinning(elevations=[]), ValueError, "elevations"),
    (lambda: patterns.spinning(elevations=[0, 95]), ValueError, "elevations"),
    (lambda: patterns.os1(48), ValueError, "channels"),
    (lambda: patterns.grid(resolution=0), ValueError, "resolution"),
    (lambda: patterns.grid(size=(-1, 1)), ValueError, "size"),
    (lambda: patterns.grid(direction=(0, 0)), ValueError, "direction"),
    (lambda: patterns.grid(direction=(0, 0, 0)), ValueError, "non-zero"),
    (lambda: patterns.as_pattern(np.zeros((4, 2))), ValueError, "(N, 3)"),
    (lambda: patterns.as_pattern(np.zeros((0, 3))), ValueError, "N >= 1"),
    (lambda: patterns.as_pattern([[1, 0, 0], [0, 0, 0]]), ValueError, "non-zero"),
    (lambda: patterns.as_pattern([[1, 0, np.nan]]), ValueError, "finite"),
    (lambda: patterns.as_pattern("abc"), TypeError, "pattern"),
])
def test_bad_input(call, err, words):
    with pytest.raises(err, match=words.replace("(", r"\(").replace(")", r"\)")):
        call()


def test_public_names():
    assert rs.patterns.spinning is patterns.spinning
