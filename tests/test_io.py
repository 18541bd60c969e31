"""Writers: PNGs and PLYs read back (by a PNG parser here and by Pillow when installed) hold what was written."""

import struct
from pathlib import Path
import zlib

import numpy as np
import pytest

from raysensor import io


def read_png(path):
    """A strict minimal PNG reader: checks the signature and every CRC; greyscale 16-bit or RGB 8-bit."""
    blob = Path(path).read_bytes()
    assert blob[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, []
    while pos < len(blob):
        (length,) = struct.unpack(">I", blob[pos:pos + 4])
        tag, body = blob[pos + 4:pos + 8], blob[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", blob[pos + 8 + length:pos + 12 + length])
        assert crc == zlib.crc32(tag + body), tag
        chunks.append((tag, body))
        pos += 12 + length
    assert chunks[0][0] == b"IHDR" and chunks[-1] == (b"IEND", b"")
    width, height, depth, colour, *_ = struct.unpack(">IIBBBBB", chunks[0][1])
    raw = zlib.decompress(b"".join(body for tag, body in chunks if tag == b"IDAT"))
    channels = {0: 1, 2: 3}[colour]
    rows = np.frombuffer(raw, np.uint8).reshape(height, 1 + width * channels * depth // 8)
    assert np.all(rows[:, 0] == 0)  # filter type 0 (none): the bytes are the samples
    samples = rows[:, 1:].copy().view(">u2" if depth == 16 else np.uint8)
    return samples.reshape(height, width, channels).squeeze(-1) if channels == 1 else samples.reshape(height, width, 3)


def read_ply(path):
    blob = Path(path).read_bytes()
    end = blob.index(b"end_header\n") + len(b"end_header\n")
    header = blob[:end].decode("ascii").splitlines()
    types = {"float": "<f4", "double": "<f8", "uchar": "u1", "char": "i1", "ushort": "<u2", "short": "<i2",
             "int": "<i4", "uint": "<u4"}
    props = [(line.split()[2], types[line.split()[1]]) for line in header if line.startswith("property")]
    count = int(next(line for line in header if line.startswith("element vertex")).split()[2])
    return header, np.frombuffer(blob[end:], dtype=props, count=count), len(blob) - end


def test_depth_png_millimetres(tmp_path):
    depth = np.array([[0.0004, 0.0016, 1.2344, 2.5], [np.inf, np.nan, -1.0, 70.0], [0, 65.535, 65.5354, 1e-4]],
                     np.float32)
    with pytest.warns(UserWarning, match="1 pixel.*deeper than 65.535.*written as 0") as caught:
        io.save_depth_png(tmp_path / "d.png", depth)
    assert caught[0].filename == __file__  # the warning points at the caller's line
    got = read_png(tmp_path / "d.png")
    assert got.dtype == np.dtype(">u2") and got.shape == (3, 4)
    # inf, nan, <= 0 -> 0 (no data); beyond 65535 mm -> 0 too, never a clipped valid-looking depth
    expected = [[0, 2, 1234, 2500], [0, 0, 0, 0], [0, 65535, 65535, 0]]
    np.testing.assert_array_equal(got, expected)
    io.save_depth_png(tmp_path / "cm.png", depth, unit=0.01)
    assert read_png(tmp_path / "cm.png")[0, 3] == 250 and read_png(tmp_path / "cm.png")[1, 3] == 7000


def test_depth_npy_is_lossless(tmp_path):
    depth = np.array([[0.0004, 531.25, np.inf], [np.nan, 1e-7, 12345.678]], np.float32)
    io.save_depth_npy(tmp_path / "d.npy", depth)
    got = np.load(tmp_path / "d.npy")
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, depth)
    io.save_depth_npy(tmp_path / "noext", depth.astype(np.float64))  # written where asked, no suffix added
    np.testing.assert_array_equal(np.load(tmp_path / "noext"), depth)


def test_depth_png_pillow(tmp_path):
    image = pytest.importorskip("PIL.Image")
    depth = np.random.default_rng(0).uniform(0.1, 60, (24, 32))
    io.save_depth_png(tmp_path / "d.png", depth)
    with image.open(tmp_path / "d.png") as img:
        assert img.size == (32, 24) and img.mode.startswith("I")
        np.testing.assert_array_equal(np.array(img), np.rint(depth * 1000).astype(np.int64))


def test_preview_colours(tmp_path):
    depth = np.array([[1.0, 2.0, 3.0], [np.inf, 0.0, 2.0]])
    io.save_depth_preview(tmp_path / "p.png", depth)
    rgb = read_png(tmp_path / "p.png")
    assert rgb.shape == (2, 3, 3)
    assert np.all(rgb[1, 0] == io.NO_HIT_RGB) and np.all(rgb[1, 1] == io.NO_HIT_RGB)
    np.testing.assert_array_equal(rgb[0, 0], io.colourise(np.array(0.0)))  # near end of the map
    np.testing.assert_array_equal(rgb[0, 2], io.colourise(np.array(1.0)))  # far end
    # by inverse depth: 2 is (1/1 - 1/2) / (1/1 - 1/3) = 3/4 of the way from 1 to 3
    np.testing.assert_array_equal(rgb[0, 1], io.colourise(np.array(0.75)))
    assert np.array_equal(rgb[0, 1], rgb[1, 2]) and rgb[0, 0].sum() > rgb[0, 1].sum() > rgb[0, 2].sum()
    io.save_depth_preview(tmp_path / "q.png", depth, vmin=0.5, vmax=2.0)
    assert np.array_equal(read_png(tmp_path / "q.png")[0, 1], rgb[0, 2])  # 2.0 is now the far end
    pil = pytest.importorskip("PIL.Image")
    with pil.open(tmp_path / "p.png") as img:
        assert img.mode == "RGB" and np.array_equal(np.array(img), rgb)


def test_ply_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(50, 3))
    fields = dict(range=rng.uniform(0, 9, 50).astype(np.float32), intensity=rng.uniform(size=50).astype(np.float64),
                  ring=rng.integers(0, 16, 50).astype(np.uint16), geomid=rng.integers(-1, 9, 50).astype(np.int32),
                  flag=rng.integers(0, 2, 50).astype(np.uint8))
    io.save_ply(tmp_path / "s.ply", pts, **fields)
    header, table, nbytes = read_ply(tmp_path / "s.ply")
    assert header[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 50"]
    assert header[3:] == ["property float x", "property float y", "property float z", "property float range",
                          "property double intensity", "property ushort ring", "property int geomid",
                          "property uchar flag", "end_header"]
    assert nbytes == 50 * (4 * 4 + 8 + 2 + 4 + 1)
    np.testing.assert_array_equal(np.stack([table["x"], table["y"], table["z"]], -1), pts.astype(np.float32))
    for name, value in fields.items():
        np.testing.assert_array_equal(table[name], value)


def test_scan_topview(tmp_path):
    pts = np.array([[1.0, 0.0, 0.5], [0.0, 2.0, 0.1], [-2.0, -2.0, 0.0], [np.nan, np.nan, np.nan]])
    io.save_scan_topview(tmp_path / "t.png", pts, origin=(0, 0), extent=4.0, size=64)
    rgb = read_png(tmp_path / "t.png")
    assert rgb.shape == (64, 64, 3)
    # world (x, y) -> column (x / 4 + 1) * 32, row (1 - y / 4) * 32
    near, far = io.colourise(np.array([0.0, 1.0]))
    assert np.array_equal(rgb[32, 40], near)      # (1, 0): the nearest point
    assert np.array_equal(rgb[48, 16], far)       # (-2, -2): the farthest
    assert np.all(rgb[16, 32] != io.BACKGROUND_RGB) and not np.array_equal(rgb[16, 32], near)  # (0, 2)
    assert np.all(rgb[32, 32] == 255)             # the origin's cross
    assert np.all(rgb[5, 5] == io.BACKGROUND_RGB)
    colored = np.any(rgb != io.BACKGROUND_RGB, -1).sum()
    assert colored == 3 * 9 + 9  # three 3 x 3 dots and a 5 + 5 - 1 pixel cross; the NaN point is skipped


def test_bad_input(tmp_path):
    with pytest.raises(ValueError, match="depth must be a non-empty"):
        io.save_depth_png(tmp_path / "x.png", np.zeros(5))
    with pytest.raises(TypeError, match="depth must be a numeric"):
        io.save_depth_png(tmp_path / "x.png", [["a"]])
    with pytest.raises(ValueError, match="unit must be"):
        io.save_depth_png(tmp_path / "x.png", np.ones((2, 2)), unit=0)
    with pytest.raises(ValueError, match="vmin and vmax"):
        io.save_depth_preview(tmp_path / "x.png", np.ones((2, 2)), vmin=0.0)
    with pytest.raises(ValueError, match="points must be"):
        io.save_ply(tmp_path / "x.ply", np.zeros((4, 2)))
    with pytest.raises(ValueError, match="field 'range' has 3 values for 4 points"):
        io.save_ply(tmp_path / "x.ply", np.zeros((4, 3)), range=np.zeros(3, np.float32))
    with pytest.raises(TypeError, match="field 'ring' has dtype int64"):
        io.save_ply(tmp_path / "x.ply", np.zeros((4, 3)), ring=np.zeros(4, np.int64))
    with pytest.raises(ValueError, match="field name 'x'"):
        io.save_ply(tmp_path / "x.ply", np.zeros((4, 3)), x=np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="points_xy must have shape"):
        io.save_scan_topview(tmp_path / "x.png", np.zeros(4))
    with pytest.raises(ValueError, match="values has 2 entries for 4 points"):
        io.save_scan_topview(tmp_path / "x.png", np.zeros((4, 2)), values=[1, 2])


def read_pcd(path):
    """A strict minimal PCD v0.7 reader (ascii or binary, COUNT 1, HEIGHT 1): header checked line by line."""
    blob = Path(path).read_bytes()
    lines, pos = [], 0
    while not (lines and lines[-1].startswith("DATA")):
        end = blob.index(b"\n", pos)
        line = blob[pos:end].decode("ascii")
        pos = end + 1
        if not line.startswith("#"):
            lines.append(line)
    head = dict(line.split(" ", 1) for line in lines)
    assert list(head) == ["VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS",
                          "DATA"]
    assert head["VERSION"] == "0.7" and head["HEIGHT"] == "1" and head["WIDTH"] == head["POINTS"]
    names, sizes, types = head["FIELDS"].split(), head["SIZE"].split(), head["TYPE"].split()
    assert set(head["COUNT"].split()) == {"1"} and len(names) == len(sizes) == len(types)
    dtype = np.dtype([(n, {"F": "<f", "U": "<u", "I": "<i"}[t] + s) for n, s, t in zip(names, sizes, types)])
    count = int(head["POINTS"])
    if head["DATA"] == "binary":
        assert len(blob) - pos == count * dtype.itemsize
        return np.frombuffer(blob[pos:], dtype)
    assert head["DATA"] == "ascii"
    rows = blob[pos:].decode("ascii").split("\n")
    assert rows[-1] == "" and len(rows) == count + 1
    out = np.empty(count, dtype)
    for i, row in enumerate(rows[:-1]):
        out[i] = tuple(float(v) if dtype[k].kind == "f" else int(v) for k, v in enumerate(row.split(" ")))
    return out


@pytest.mark.parametrize("binary", [True, False])
def test_pcd_read_back(tmp_path, binary):
    rng = np.random.default_rng(3)
    cloud = np.empty(50, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"),
                          ("time", "<f4"), ("geomid", "<i4")])
    for name in ("x", "y", "z", "intensity", "time"):
        cloud[name] = rng.normal(size=50) * 100
    cloud["x"][3] = np.nan  # a kept miss
    cloud["ring"] = rng.integers(0, 65535, 50)
    cloud["geomid"] = rng.integers(-1, 1000, 50)
    path = tmp_path / "cloud.pcd"
    io.save_pcd(path, cloud, binary=binary)
    back = read_pcd(path)
    assert back.dtype.names == cloud.dtype.names and back.dtype == cloud.dtype
    for name in cloud.dtype.names:
        np.testing.assert_array_equal(back[name], cloud[name])  # %.9g round-trips float32 exactly
    xyz = rng.normal(size=(7, 3))
    io.save_pcd(path, xyz, binary=binary)
    back = read_pcd(path)
    assert back.dtype.names == ("x", "y", "z")
    np.testing.assert_array_equal(np.stack([back["x"], back["y"], back["z"]], 1), xyz.astype(np.float32))


def test_pcd_bad_input(tmp_path):
    with pytest.raises(ValueError, match="structured array or a numeric"):
        io.save_pcd(tmp_path / "a.pcd", np.zeros((4, 2)))
    with pytest.raises(TypeError, match="field 'name'"):
        io.save_pcd(tmp_path / "a.pcd", np.zeros(3, [("x", "<f4"), ("name", "U4")]))
