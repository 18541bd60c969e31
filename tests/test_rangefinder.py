"""rs.rangefinders against MuJoCo's own rangefinder sensors (mj_forward -> data.sensordata)."""

import mujoco
import numpy as np
import pytest

import raysensor as rs
from raysensor.sensors.rangefinder import FIELD_DIM

XML = """<mujoco><worldbody>
  <geom name="floor" type="plane" size="0 0 1"/>
  <geom name="wall" type="plane" size="3 2 1" pos="4 0 2" euler="0 -90 0"/>
  <geom name="s1" type="sphere" size="0.5" pos="2 1 0.5"/>
  <geom name="s2" type="sphere" size="0.4" pos="0 0 1.35" contype="0" conaffinity="0" group="4"/>
  <site name="down" pos="0.6 0 3" euler="0 180 0"/>
  <site name="up" pos="0 0 4"/>
  <camera name="overhead" pos="0.5 0 2.5" fovy="60" resolution="7 5"/>
  <body name="arm" pos="0 0 1">
    <joint name="yaw" type="hinge" axis="0 0 1"/><joint name="pitch" type="hinge" axis="0 1 0"/>
    <geom name="arm" type="sphere" size="0.2"/>
    <site name="tip" pos="0.3 0 0" euler="0 90 0"/>
    <site name="tilted" pos="0 0.1 0.1" euler="20 60 -30"/>
    <camera name="eye" pos="0.2 0 0.3" xyaxes="0 -1 0 0.3 0 1" fovy="70" resolution="6 4"/>
    <camera name="ortho" pos="0.2 0 0" xyaxes="0 -1 0 0 0 1" projection="orthographic" fovy="1.5" resolution="3 4"/>
    <camera name="pinhole" pos="0.2 0 0" xyaxes="0 -1 0 0.2 0 1" resolution="5 3"
            sensorsize="0.01 0.008" focal="0.008 0.009" principal="0.001 -0.0005"/>
  </body>
  <body name="slider" pos="0.6 0 0.5"><joint name="x" type="slide" axis="1 0 0"/>
    <geom name="puck" type="sphere" size="0.3"/></body>
</worldbody>
<sensor>
  <jointpos joint="yaw"/>
  <rangefinder site="down"/>
  <rangefinder site="up" data="dist dir origin point normal depth"/>
  <framepos objtype="site" objname="tip"/>
  <rangefinder site="tip" data="dist dir origin point normal depth"/>
  <rangefinder site="tip" data="point normal" cutoff="0.8"/>
  <rangefinder site="tilted" data="dir depth"/>
  <rangefinder site="tilted" data="dist origin normal" cutoff="1.5"/>
  <rangefinder camera="eye" data="dist dir origin point normal depth"/>
  <rangefinder camera="overhead" data="dist normal depth"/>
  <rangefinder camera="ortho" data="dist origin point depth"/>
  <rangefinder camera="pinhole" data="dist dir" cutoff="3"/>
</sensor></mujoco>"""

QPOS = [[0, 0, 0], [0.8, 0.3, 1.2], [2.5, -0.6, -0.5], [-1.2, 1.0, 0.9], [3.1, -1.0, 0.25], [3.1, -0.2, 0.0],
        [0.0, -1.3, 0.0]]


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(XML)


@pytest.fixture(scope="module")
def rf(model):
    return rs.Rangefinders(model)


def posed(model, qpos):
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    return data


def per_ray(rf, k, values):
    """Sensor k's values as {field: (nray, dim)}."""
    fields = rf.fields[k]
    width = sum(FIELD_DIM[f] for f in fields)
    block = values[rf.adr[k]:rf.adr[k] + rf.dim[k]].reshape(-1, width)
    out, col = {}, 0
    for f in fields:
        out[f] = block[:, col:col + FIELD_DIM[f]]
        col += FIELD_DIM[f]
    return out


def test_layout(model, rf):
    assert rf.sensor_ids.tolist() == [1, 2, 4, 5, 6, 7, 8, 9, 10, 11]
    assert rf.size == sum(model.sensor_dim[rf.sensor_ids])
    adr, dim = model.sensor_adr, model.sensor_dim
    assert rf.sensordata_index.tolist() == [i for s in rf.sensor_ids for i in range(adr[s], adr[s] + dim[s])]
    assert rf.fields[1] == ("dist", "dir", "origin", "point", "normal", "depth")
    assert rf.fields[5] == ("dist", "origin", "normal") and rf.fields[4] == ("dir", "depth")
    # each ray excludes its sensor's body: world (down, up, overhead), arm (tip, tilted, cameras)
    assert sorted(set(rf._body.tolist())) == [0, model.body("arm").id]
    assert rf.nray == 6 + 24 + 35 + 12 + 15  # 6 sites, then pixels


def missed(v):
    """Per ray: did MuJoCo miss? (dist or depth -1, else zero normal and point)."""
    for f in ("dist", "depth"):
        if f in v:
            return v[f][:, 0] == -1
    return np.all(np.concatenate([v[f] for f in ("normal", "point", "dir") if f in v], axis=1) == 0, axis=1)


@pytest.mark.parametrize("qpos", QPOS)
def test_matches_sensordata_float32(model, rf, qpos):
    data = posed(model, qpos)
    out = rf(data)
    ref = data.sensordata[rf.sensordata_index]
    assert out.dtype == np.float32 and out.shape == (rf.size,)
    np.testing.assert_allclose(out, ref, rtol=4e-6, atol=4e-6)
    for k, s in enumerate(rf.sensor_ids):
        ours, theirs = per_ray(rf, k, out), per_ray(rf, k, ref)
        miss = missed(theirs)
        assert np.array_equal(missed(ours), miss), f"sensor {s}"
        for f in set(theirs) - {"origin"}:
            # MuJoCo's miss conventions (-1 / zeros) and clamped values are reproduced exactly
            np.testing.assert_array_equal(ours[f][miss], theirs[f][miss], err_msg=f"sensor {s} field {f}")
            cutoff = model.sensor_cutoff[s]
            clamped = (np.abs(theirs[f]) == cutoff) & (cutoff > 0)
            np.testing.assert_array_equal(ours[f][clamped], theirs[f][clamped].astype(np.float32), err_msg=f"{s} {f}")


def test_scene_is_rich(model, rf):
    """The poses above exercise hits and misses on every sensor but "up" (never hits), and the cutoff."""
    hits, misses, clamped = set(), set(), 0
    for q in QPOS:
        data = posed(model, q)
        ref = data.sensordata[rf.sensordata_index]
        for k, s in enumerate(rf.sensor_ids):
            miss = missed(per_ray(rf, k, ref))
            if miss.any():
                misses.add(k)
            if (~miss).any():
                hits.add(k)
            if model.sensor_cutoff[s]:
                clamped += int(np.sum(np.abs(ref[rf.adr[k]:rf.adr[k] + rf.dim[k]]) == model.sensor_cutoff[s]))
    assert hits == set(range(len(rf.sensor_ids))) - {1}
    assert {0, 1, 2, 3, 7, 8} <= misses and clamped > 10, (misses, clamped)


def test_exclusion_rules(model, rf):
    """A site on the world body excludes every world geom; a camera its own body."""
    data = posed(model, [0, 0, 0])
    down = per_ray(rf, 0, rf(data))["dist"][0, 0]
    # straight down from (0.6, 0, 3): the world sphere s2 and the floor are excluded, the puck is hit
    assert down == pytest.approx(3 - 0.8, abs=1e-6) and data.sensordata[model.sensor_adr[1]] == pytest.approx(2.2)
    data2 = posed(model, [0, 0, 5])  # the puck slides away: nothing but world geoms below
    assert per_ray(rf, 0, rf(data2))["dist"][0, 0] == -1 == data2.sensordata[model.sensor_adr[1]]


def test_float64_and_batch(model):
    rf64 = rs.Rangefinders(model, precision="float64")
    worlds = [posed(model, q) for q in QPOS]
    batch = rf64(worlds)
    assert batch.shape == (len(QPOS), rf64.size) and batch.dtype == np.float64
    for w, data in enumerate(worlds):
        np.testing.assert_allclose(batch[w], data.sensordata[rf64.sensordata_index], rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(batch[w], rf64(data))
    np.testing.assert_array_equal(rs.rangefinders(model, worlds[1], precision="float64"), batch[1])


def test_no_rangefinders():
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    data = mujoco.MjData(model)
    assert rs.rangefinders(model, data).shape == (0,)


def test_bad_input(model, rf):
    with pytest.raises(TypeError, match="model"):
        rs.Rangefinders("model.xml")
    with pytest.raises(ValueError, match="precision"):
        rs.Rangefinders(model, precision="half")
    with pytest.raises(TypeError, match="data"):
        rf(None)
    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="another model"):
        rf(mujoco.MjData(other))
