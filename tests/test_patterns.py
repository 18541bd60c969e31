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


# ---------------------------------------------------------------- non-repetitive (Livox-style) patterns


def test_rosette_against_its_closed_form():
    """Frame k's ray i is sample j = k n + i at t = j / rate of the two-prism sum (degrees)."""
    seq = patterns.rosette(fov=(60.0, 40.0), points_per_second=50_000, frame_rate=20.0, prism_rates=(97.3, -61.9))
    n = 2500
    assert len(seq) == n and seq.frame_period == pytest.approx(0.05)
    for k in (0, 1, 7):
        p = seq.frame(k)
        t = (k * n + np.arange(n)) / 50_000
        az = 15.0 * (np.cos(2 * np.pi * 97.3 * t) + np.cos(2 * np.pi * -61.9 * t))
        el = 10.0 * (np.sin(2 * np.pi * 97.3 * t) + np.sin(2 * np.pi * -61.9 * t))
        a, e = np.radians(az), np.radians(el)
        expected = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=1)
        np.testing.assert_allclose(p.directions, expected, atol=1e-9)
        np.testing.assert_allclose(p.time, np.arange(n) / 50_000, atol=1e-12)
        assert np.all(p.ring == 0) and np.all(p.origins == 0)
    # inside the field of view's ellipse, and reaching its edge
    p = seq.frame(0)
    assert np.max((p.azimuth / 30) ** 2 + (p.elevation / 20) ** 2) <= 1 + 1e-12
    assert np.max(np.abs(p.azimuth)) > 29.9


def coverage(frames, half=19.2, cell=0.5):
    """The fraction of cells of a cell-degree grid inside a circular field of view that rays reach."""
    az = np.concatenate([f.azimuth for f in frames])
    el = np.concatenate([f.elevation for f in frames])
    edges = np.arange(-half, half + cell, cell)
    counts, _, _ = np.histogram2d(az, el, [edges, edges])
    centre = (edges[:-1] + cell / 2)
    inside = centre[:, None] ** 2 + centre[None, :] ** 2 < (half - cell) ** 2
    return np.mean(counts[inside] > 0)


def test_rosette_coverage_grows_over_frames_and_repeats_only_after_its_period():
    seq = patterns.livox("mid40")  # 38.4 degrees, 100k points/s, 10 Hz
    assert seq.period == pytest.approx(10.0)
    frames = [seq.frame(k) for k in range(101)]
    c1, c5, c10 = (coverage(frames[:k]) for k in (1, 5, 10))
    assert c1 < c5 < c10 and c1 < 0.5 and c10 > 0.95, (c1, c5, c10)
    first = frames[0].directions
    # no frame within the period repeats frame 0's rays; frame 100 (10 s later) does
    for k in range(1, 100):
        assert np.max(np.linalg.norm(frames[k].directions - first, axis=1)) > 1e-3, k
    np.testing.assert_allclose(frames[100].directions, first, atol=1e-12)


def test_mid360_style_spans_its_field_and_numbers_its_lasers():
    seq = patterns.livox("mid360")
    assert len(seq) == 20_000 and seq.period == pytest.approx(10.0)
    p = seq.frame(3)
    assert p.elevation.min() >= -7 - 1e-9 and p.elevation.max() <= 52 + 1e-9
    assert p.elevation.min() < -6.9 and p.elevation.max() > 51.9
    np.testing.assert_array_equal(p.ring, np.arange(20_000) % 4)
    t = (3 * 20_000 + np.arange(20_000)) / 200_000
    az = np.mod(360 * (10 * t + p.ring / 4) + 180, 360) - 180
    np.testing.assert_allclose(np.cos(np.radians(p.azimuth - az)), 1, atol=1e-12)
    el = 22.5 + 29.5 * np.sin(2 * np.pi * (173.3 * t + p.ring / 4))
    np.testing.assert_allclose(p.elevation, el, atol=1e-8)
    # every 10-degree azimuth sector is reached in one frame
    assert len(np.unique(np.floor(p.azimuth / 10))) == 36
    assert np.max(np.linalg.norm(seq.frame(4).directions - p.directions, axis=1)) > 1e-3


def test_livox_presets_have_their_published_fields_and_rates():
    for name, (h, v, rate) in {"mid40": (38.4, 38.4, 100_000), "mid70": (70.4, 70.4, 100_000),
                               "avia": (70.4, 77.2, 240_000), "horizon": (81.7, 25.1, 240_000),
                               "tele15": (14.5, 16.2, 240_000), "hap": (120.0, 25.0, 452_000)}.items():
        seq = patterns.livox(name)
        assert len(seq) == rate // 10 and seq.frame_period == pytest.approx(0.1), name
        az, el = (np.concatenate([getattr(seq.frame(k), a) for k in range(5)]) for a in ("azimuth", "elevation"))
        assert np.ptp(az) <= h + 1e-9 and np.ptp(az) > 0.99 * h, name
        assert np.ptp(el) <= v + 1e-9 and np.ptp(el) > 0.99 * v, name


def test_from_csv_reads_time_azimuth_zenith_and_continues_across_frames(tmp_path):
    rows = np.array([[0.000, 0.0, 90.0], [0.001, 10.0, 80.0], [0.002, -20.0, 100.0], [0.003, 90.0, 45.0],
                     [0.004, 180.0, 0.0]])
    path = tmp_path / "scan.csv"
    path.write_text("Time/s,Azimuth/deg,Zenith/deg\n" + "\n".join(",".join(map(str, r)) for r in rows))
    seq = patterns.from_csv(path, rays_per_frame=2)
    f0, f1, f2 = (seq.frame(k) for k in range(3))
    a, z = np.radians(rows[:2, 1]), np.radians(rows[:2, 2])
    np.testing.assert_allclose(f0.directions, np.stack([np.sin(z) * np.cos(a), np.sin(z) * np.sin(a), np.cos(z)], 1),
                               atol=1e-12)
    np.testing.assert_allclose(f0.elevation, [0, 10])
    np.testing.assert_allclose(f1.elevation, [-10, 45])
    # frame 2 wraps from the last row to the first; its times run on by the file's 5 ms
    np.testing.assert_allclose(f2.elevation, [90, 0])
    np.testing.assert_allclose(f2.time, [0, 0.001])
    assert seq.period == pytest.approx(0.005) and seq.frame_period == pytest.approx(0.002)
    # the default frame size: the rows per 1 / frame_rate seconds
    assert len(patterns.from_csv(path, frame_rate=500.0)) == 2
    # no header, too few columns
    bare = tmp_path / "bare.csv"
    bare.write_text("0,0,90\n0.1,5,85\n")
    assert len(patterns.from_csv(bare, frame_rate=10.0)) == 1
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0\n1,1\n")
    with pytest.raises(ValueError, match="3 columns"):
        patterns.from_csv(bad)


def test_livox_bad_input():
    with pytest.raises(ValueError, match="name must be one of"):
        patterns.livox("mid100")
    with pytest.raises(ValueError, match="fov"):
        patterns.rosette(fov=200)
    with pytest.raises(ValueError, match="prism_rates must differ"):
        patterns.rosette(prism_rates=(50, 50))
    with pytest.raises(ValueError, match="whole number of rays per frame"):
        patterns.rosette(points_per_second=1000, frame_rate=3)
    with pytest.raises(TypeError, match="frame must be an int"):
        patterns.livox("avia").frame(1.5)
    with pytest.raises(ValueError, match="frame must be >= 0"):
        patterns.livox("avia").frame(-1)


def test_patterns_import_by_their_module_path():
    import raysensor
    from raysensor.patterns import vlp16

    assert vlp16 is raysensor.patterns.vlp16
