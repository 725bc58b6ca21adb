"""The depth camera's fast paths (issue 26): the fully unrolled obstacle fold and the
per-tile obstacle lists, against ``mujoco.mj_ray`` and the scan-based caster."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_raycast import mj_ray_distances, random_origins, random_scene

from uavjax import raycast, sensors
from uavjax.config import ConfigError, from_dict

#: A small camera: 12 × 10 pixels (tiles of 4 leave a short last row of tiles).
CFG = sensors.SensorConfig(depth_width=12, depth_height=10, depth_max=15.0,
                           max_boxes=12, max_cylinders=12)


def camera_case(seed: int, n: int = 12):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, kb=20, kc=20, extent=30.0)
    origins = random_origins(rng, scene, n, extent=30.0)
    ang = rng.uniform(0.0, 2 * np.pi, n)
    headings = np.c_[np.cos(ang), np.sin(ang), np.zeros(n)].astype(np.float32)
    return scene, origins, headings


def raster(scene, origins, headings, cfg):
    f = jax.jit(jax.vmap(lambda p, h: sensors.depth_raster_with_overflow(
        scene, p, h, cfg)))
    depth, overflow = f(jnp.asarray(origins), jnp.asarray(headings))
    return np.asarray(depth), np.asarray(overflow)


def reference_raster(scene, origins, headings, cfg):
    """Planar depth from mj_ray distances (float64), clipped and scaled as documented."""
    local, cos = sensors._camera_local(cfg)
    dirs = np.asarray(sensors.camera_directions(jnp.asarray(headings), cfg))
    dirs = dirs.reshape(len(origins), -1, 3)
    dist, _ = mj_ray_distances(scene, origins, dirs, cfg.depth_ray_range)
    planar = np.minimum(dist * cos, cfg.depth_max) / cfg.depth_max
    return planar.reshape(len(origins), cfg.depth_height, cfg.depth_width)


@pytest.mark.parametrize("tile", [0, 4])
def test_depth_matches_mj_ray(tile):
    scene, origins, headings = camera_case(3)
    cfg = dataclasses.replace(CFG, depth_tile=tile, depth_tile_capacity=3)
    ours, overflow = raster(scene, origins, headings, cfg)
    ref = reference_raster(scene, origins, headings, cfg)
    ok = ~overflow
    assert ok.mean() > 0.5
    assert (ref[ok] < 1.0).mean() > 0.15  # obstacles and ground are seen
    np.testing.assert_allclose(ours[ok], ref[ok], atol=1e-4 / cfg.depth_max, rtol=0)


def test_unrolled_fold_equals_scan_caster():
    """The camera's fully unrolled fold: the scan-based caster's distances to float
    rounding (1 ulp measured), and the range sensors' path untouched (unroll_all=0)."""
    scene, origins, headings = camera_case(4)
    dirs = sensors.camera_directions(jnp.asarray(headings), CFG).reshape(
        len(origins), -1, 3)
    kw = dict(max_boxes=12, max_cylinders=12)
    f = jax.jit(raycast.cast_rays_with_overflow,
                static_argnames=("max_boxes", "max_cylinders", "unroll_all"))
    scan, o1 = f(scene, jnp.asarray(origins), dirs, 20.0, **kw)
    full, o2 = f(scene, jnp.asarray(origins), dirs, 20.0, unroll_all=64, **kw)
    np.testing.assert_array_equal(np.asarray(o1), np.asarray(o2))
    np.testing.assert_allclose(np.asarray(full), np.asarray(scan), rtol=1e-6,
                               atol=1e-6)


def single_cast_raster(scene, origins, headings, cfg):
    """The reference: the camera as cast before issue 26's chunks, one
    ``cast_rays_with_overflow`` call over all its rays (broad phase inside)."""
    local, cos = sensors._camera_local(cfg)

    def one(p, h):
        frame = sensors.heading_frame(h)
        loc = jnp.asarray(local, jnp.float32)
        dirs = loc[:, 0:1] * frame[0] + loc[:, 1:2] * frame[1] + loc[:, 2:3] * frame[2]
        dist, over = raycast.cast_rays_with_overflow(
            scene, p, dirs, cfg.depth_ray_range, broad_phase=cfg.broad_phase,
            max_boxes=cfg.max_boxes, max_cylinders=cfg.max_cylinders,
            unroll_all=raycast.FULL_UNROLL_MAX)
        planar = jnp.minimum(dist * jnp.asarray(cos, jnp.float32), cfg.depth_max)
        return (planar / cfg.depth_max).reshape(cfg.depth_height, cfg.depth_width), over

    depth, overflow = jax.jit(jax.vmap(one))(jnp.asarray(origins), jnp.asarray(headings))
    return np.asarray(depth), np.asarray(overflow)


@pytest.mark.parametrize("size", [(12, 10), (7, 5)])
def test_chunked_camera_equals_single_cast(size):
    """The camera's rays cast in CAMERA_CHUNKS loop steps (an odd count padded): the
    single cast's raster and overflow flag to the bit, broad phase cutting or not."""
    scene, origins, headings = camera_case(7)
    for capacity in (6, 64):  # 20 + 20 obstacles: cut down, or used whole
        cfg = dataclasses.replace(CFG, depth_width=size[0], depth_height=size[1],
                                  max_boxes=capacity, max_cylinders=capacity)
        ours, over = raster(scene, origins, headings, cfg)
        ref, ref_over = single_cast_raster(scene, origins, headings, cfg)
        assert (ref < 1.0).mean() > 0.15
        np.testing.assert_array_equal(over, ref_over)
        np.testing.assert_array_equal(ours, ref)


@pytest.mark.parametrize("side", [3])
def test_tiles_equal_untiled_where_no_overflow(side):
    scene, origins, headings = camera_case(5)
    cfg = dataclasses.replace(CFG, depth_tile=side, depth_tile_capacity=4)
    base, base_over = raster(scene, origins, headings, CFG)
    tiled, over = raster(scene, origins, headings, cfg)
    assert np.all(over >= base_over)  # the tiles' flag includes the broad phase's
    ok = ~over
    assert ok.mean() > 0.5
    np.testing.assert_allclose(tiled[ok], base[ok], rtol=0, atol=1e-6)


def test_tile_overflow_is_flagged():
    """Capacity 1 in a dense scene: every tile that needs more says so, and where the
    raster differs from the untiled one the flag is set."""
    scene, origins, headings = camera_case(6)
    cfg = dataclasses.replace(CFG, depth_tile=5, depth_tile_capacity=1)
    base, _ = raster(scene, origins, headings, CFG)
    tiled, over = raster(scene, origins, headings, cfg)
    differs = np.abs(tiled - base).max(axis=(1, 2)) > 1e-6
    assert differs.any()  # capacity 1 must drop something here
    assert np.all(over[differs])


def test_tile_layout_covers_every_pixel_once():
    cfg = dataclasses.replace(CFG, depth_tile=4)
    pixels, slot, axis, half = sensors._camera_tiles(cfg)
    assert pixels.reshape(-1)[slot].tolist() == list(range(12 * 10))
    local, _ = sensors._camera_local(cfg)
    # Every ray of a tile lies within its cone (dense check against the stored angle).
    ang = np.arccos(np.clip(np.einsum("tpk,tk->tp", local[pixels], axis), -1, 1))
    assert np.all(ang <= half[:, None] + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0, rtol=1e-12)


def test_tile_config_errors():
    with pytest.raises(ConfigError, match="depth_tile"):
        from_dict(sensors.SensorConfig, {"depth_tile": -1})
    with pytest.raises(ConfigError, match="depth_tile_capacity"):
        from_dict(sensors.SensorConfig, {"depth_tile_capacity": 0})
