"""The kernels compile for CUDA too (NVRTC, no GPU needed); where a GPU exists, they run and agree."""

import mujoco
import numpy as np
import pytest
import warp as wp

import raysensor as rs
from raysensor.kernels.cast import ray_kernel
from raysensor.kernels.types import GEOM_TYPES, TILE_ROWS_CUDA


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("cull, variants", [(False, False), (True, False), (True, True)])
def test_kernels_compile_for_cuda(precision, cull, variants, tmp_path):
    kernel = ray_kernel(precision, tuple(sorted(GEOM_TYPES)), cull=cull, exclude_per_ray=variants, moving=variants,
                        rows=TILE_ROWS_CUDA)
    try:
        built = wp.compile_aot_module(kernel.module, arch=90, module_dir=tmp_path)
    except RuntimeError as err:  # a Warp build without NVRTC
        pytest.skip(f"no CUDA compiler in this Warp build: {err}")
    assert built and all(p.stat().st_size > 0 for p in built)


@pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")
def test_cuda_matches_cpu():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="0 0 1"/>'
        + "".join(f'<geom size="0.3" pos="{x} {y} 0.5"/>' for x in range(-3, 4) for y in range(-3, 4))
        + "</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    vec = np.random.default_rng(0).normal(size=(100000, 3))
    cpu = rs.ray(model, data, [0.1, 0.2, 3.0], vec)
    gpu = rs.ray(model, data, [0.1, 0.2, 3.0], vec, device="cuda:0")
    # no FMA contraction on either side: the same float32 operations give the same bits
    for a, b in zip(cpu, gpu):
        np.testing.assert_array_equal(a, b)
