import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.config import ConfigError
from uavjax.scenes import (
    PRESETS,
    build_grid,
    make_scene,
    make_scene_fn,
    nearby,
    nearby_in_grid,
    point_clearance,
    sample_target,
    scene_config,
)


def np_clearance(scene, p):
    """Independent NumPy signed distance to the scene (boxes, cylinders, ground)."""
    s = jax.device_get(scene)
    best = p[2]
    for c, h, v in zip(s.box_center, s.box_half, s.box_valid, strict=True):
        if v:
            q = np.abs(p - c) - h
            best = min(best, np.linalg.norm(np.maximum(q, 0)) + min(q.max(), 0))
    for c, r, hh, v in zip(
        s.cyl_center, s.cyl_radius, s.cyl_height, s.cyl_valid, strict=True
    ):
        if v:
            radial = np.hypot(*(p[:2] - c)) - r
            axial = abs(p[2] - hh / 2) - hh / 2
            out = np.hypot(max(radial, 0), max(axial, 0))
            best = min(best, out + min(max(radial, axial), 0))
    return best


@pytest.mark.parametrize("name", PRESETS)
def test_preset_shapes_and_ranges(name, preset_scenes):
    cfg = scene_config(name)
    s = preset_scenes[name]
    assert s.box_center.shape == (cfg.num_boxes, 3)
    assert s.box_half.shape == (cfg.num_boxes, 3)
    assert s.cyl_center.shape == (cfg.num_cylinders, 2)
    assert s.cyl_valid.shape == (cfg.num_cylinders,)
    assert s.box_valid.dtype == jnp.bool_
    assert float(s.arena_half) == 600.0 and float(s.ceiling) == 120.0
    b = np.asarray(s.box_valid)
    # Boxes stand on the ground and padding is zero-size.
    np.testing.assert_allclose(s.box_center[b, 2], s.box_half[b, 2], rtol=1e-6)
    assert np.all(np.asarray(s.box_half)[~b] == 0)
    assert np.all(np.asarray(s.cyl_radius)[~np.asarray(s.cyl_valid)] == 0)
    heights = np.concatenate(
        [
            2 * np.asarray(s.box_half)[b, 2],
            np.asarray(s.cyl_height)[np.asarray(s.cyl_valid)],
        ]
    )
    assert np.all(np.isfinite(heights)) and heights.min() > 0


def test_urban_heights_follow_spec(urban_scene):
    b = np.asarray(urban_scene.box_valid)
    h = 2 * np.asarray(urban_scene.box_half)[b, 2]
    assert h.min() >= 8.0 - 1e-4 and h.max() <= 90.0 + 1e-4
    assert np.mean(h > 30) > 0.5  # many above the usual flight height
    assert np.mean(h < 18) > 0.1  # some low enough to climb over


@pytest.mark.parametrize("name", PRESETS)
def test_start_clear_radius(name, preset_scenes):
    cfg = scene_config(name)
    s = jax.device_get(preset_scenes[name])
    start = np.asarray(cfg.start)
    b, c = s.box_valid, s.cyl_valid
    gap = np.maximum(np.abs(s.box_center[b, :2] - start[:2]) - s.box_half[b, :2], 0)
    assert np.all(np.linalg.norm(gap, axis=-1) >= cfg.start_clear_radius - 1e-3)
    d = np.linalg.norm(s.cyl_center[c] - start[:2], axis=-1) - s.cyl_radius[c]
    assert np.all(d >= cfg.start_clear_radius - 1e-3)


@pytest.mark.parametrize("name", PRESETS)
def test_targets_in_range_and_clear(name, preset_scenes):
    cfg = scene_config(name)
    s = preset_scenes[name]
    keys = jax.random.split(jax.random.key(1), 500)
    t = np.asarray(jax.jit(jax.vmap(sample_target, (None, 0)))(s, keys))
    dist = np.linalg.norm(t[:, :2] - np.asarray(cfg.start[:2]), axis=-1)
    assert dist.min() >= cfg.target_distance[0] - 1e-3
    assert dist.max() <= cfg.target_distance[1] + 1e-3
    assert t[:, 2].min() >= cfg.target_height[0] - 1e-4
    assert t[:, 2].max() <= cfg.target_height[1] + 1e-4
    # Never inside an obstacle: checked against an independent NumPy distance.
    for p in t[:60]:
        assert np_clearance(s, p) >= cfg.target_clearance - 1e-3
    # Bearings cover the circle.
    bearing = np.arctan2(t[:, 1], t[:, 0])
    assert np.histogram(bearing, bins=8)[0].min() > 20


def test_point_clearance_matches_numpy(urban_scene, preset_scenes):
    rng = np.random.default_rng(0)
    for s in (urban_scene, preset_scenes["forest"]):
        pts = rng.uniform([-600, -600, -2], [600, 600, 60], size=(40, 3))
        got = np.asarray(jax.vmap(point_clearance, (None, 0))(s, jnp.asarray(pts)))
        want = np.array([np_clearance(s, p) for p in pts])
        np.testing.assert_allclose(got, want, atol=1e-3)


def test_deterministic_and_vmap_equals_loop():
    cfg = scene_config("rural")
    fn = jax.jit(make_scene_fn(cfg))
    keys = jax.random.split(jax.random.key(3), 3)
    batched = jax.vmap(make_scene_fn(cfg))(keys)
    for i, k in enumerate(keys):
        single = fn(k)
        for a, b in zip(jax.tree.leaves(single), jax.tree.leaves(batched), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[i])
    again = fn(keys[0])
    np.testing.assert_array_equal(
        np.asarray(again.cyl_center), np.asarray(fn(keys[0]).cyl_center)
    )
    other = fn(keys[1])
    assert not np.array_equal(
        np.asarray(other.cyl_center), np.asarray(again.cyl_center)
    )


def test_second_call_does_not_recompile():
    fn = jax.jit(make_scene_fn(scene_config("forest")))
    fn(jax.random.key(0))
    size = fn._cache_size()
    fn(jax.random.key(1))
    assert fn._cache_size() == size == 1


@pytest.mark.parametrize("name", PRESETS)
def test_nearby_keeps_every_obstacle_in_reach(name, preset_scenes):
    """The broad phase keeps exactly the obstacles within the radius on the presets."""
    s = preset_scenes[name]
    rng = np.random.default_rng(1)
    pts = jnp.asarray(
        rng.uniform([-600, -600, 0], [600, 600, 60], size=(300, 3)), jnp.float32
    )
    query = jax.jit(jax.vmap(nearby, (None, 0, None, None, None)), static_argnums=(3, 4))
    sub, overflow = query(s, pts, 30.0, 16, 16)
    assert not bool(jnp.any(overflow))
    full_b = np.asarray(s.box_valid)
    full_c = np.asarray(s.cyl_valid)
    sd = jax.device_get(s)
    for i in range(0, 300, 10):
        p = np.asarray(pts[i])
        gap = np.maximum(np.abs(p - sd.box_center) - sd.box_half, 0)
        want_b = full_b & (np.linalg.norm(gap, axis=-1) <= 30.0)
        got_b = np.asarray(sub.box_center[i])[np.asarray(sub.box_valid[i])]
        assert len(got_b) == want_b.sum()
        radial = np.maximum(
            np.linalg.norm(p[:2] - sd.cyl_center, axis=-1) - sd.cyl_radius, 0
        )
        axial = max(0.0, 0.0) + np.maximum(p[2] - sd.cyl_height, 0)
        want_c = full_c & (np.hypot(radial, axial) <= 30.0)
        assert int(np.asarray(sub.cyl_valid[i]).sum()) == want_c.sum()


def np_within(sd, p, radius):
    """Independent NumPy sets of box and cylinder indices within ``radius`` of ``p``."""
    gap = np.maximum(np.abs(p - sd.box_center) - sd.box_half, 0)
    boxes = np.flatnonzero(sd.box_valid & (np.linalg.norm(gap, axis=-1) <= radius))
    radial = np.maximum(np.linalg.norm(p[:2] - sd.cyl_center, axis=-1) - sd.cyl_radius, 0)
    axial = np.maximum(p[2] - sd.cyl_height, 0) + max(-p[2], 0)
    cyls = np.flatnonzero(sd.cyl_valid & (np.hypot(radial, axial) <= radius))
    return boxes, cyls


@pytest.mark.parametrize("name", PRESETS)
def test_grid_broad_phase_equals_numpy(name, preset_scenes):
    """Through the grid, the broad phase keeps exactly the obstacles within the radius —
    also beyond the arena edge and for points on cell borders."""
    s = preset_scenes[name]
    sd = jax.device_get(s)
    grid = build_grid(s, 35.0)
    assert not bool(jnp.any(grid.overflow))
    rng = np.random.default_rng(2)
    pts = rng.uniform([-660, -660, 0], [660, 660, 60], size=(200, 3))
    pts[:20, :2] = np.round(pts[:20, :2] / 20.0) * 20.0  # on cell corners
    query = jax.jit(jax.vmap(nearby_in_grid, (None, None, 0, None, None, None)),
                    static_argnums=(4, 5))
    sub, overflow = query(s, grid, jnp.asarray(pts, jnp.float32), 35.0, 64, 64)
    assert not bool(jnp.any(overflow))
    sub = jax.device_get(sub)
    for i, p in enumerate(pts):
        boxes, cyls = np_within(sd, p, 35.0)
        got_b = sub.box_center[i][sub.box_valid[i]]
        np.testing.assert_allclose(np.sort(got_b, 0), np.sort(sd.box_center[boxes], 0))
        got_c = sub.cyl_center[i][sub.cyl_valid[i]]
        np.testing.assert_allclose(np.sort(got_c, 0), np.sort(sd.cyl_center[cyls], 0))
    # A radius beyond the grid's reach is flagged, not silently cut.
    _, over = nearby_in_grid(s, grid, jnp.zeros(3), 50.0, 16, 16)
    assert bool(over)


def test_grid_targets_equal_full_scene_targets(urban_scene):
    grid = build_grid(urban_scene, 40.0)
    keys = jax.random.split(jax.random.key(3), 256)
    full = jax.jit(jax.vmap(sample_target, (None, 0)))(urban_scene, keys)
    fast = jax.jit(jax.vmap(sample_target, (None, 0, None)))(urban_scene, keys, grid)
    np.testing.assert_array_equal(np.asarray(full), np.asarray(fast))


def test_build_grid_rejects_bad_sizes(urban_scene):
    with pytest.raises(ValueError, match="reach and cell must be > 0"):
        build_grid(urban_scene, 0.0)


def test_nearby_reports_overflow(urban_scene):
    _, overflow = nearby(urban_scene, jnp.array([100.0, 100.0, 10.0]), 200.0, 4, 4)
    assert bool(overflow)


@pytest.mark.parametrize(
    "override, key",
    [
        ({"target_distance": [500.0, 100.0]}, "scene.target_distance: min 500.0"),
        ({"grid": {"lots_per_side": -1}}, "scene.grid.lots_per_side: must be >= 0"),
        ({"treez": {}}, "scene.treez: unknown key"),
        ({"start": [0.0, 0.0, 500.0]}, "scene.start: altitude"),
        ({"trees": {"radius": [3.0, 1.0]}}, "scene.trees.radius: min 3.0"),
    ],
)
def test_bad_scene_config_is_one_line_error(override, key):
    with pytest.raises(ConfigError) as e:
        scene_config("urban", override)
    assert str(e.value).startswith(key), str(e.value)


def test_unknown_preset():
    with pytest.raises(ConfigError, match="unknown preset 'moon'"):
        make_scene("moon", jax.random.key(0))


@pytest.mark.parametrize("name", ["env", "td3", "train", "scenes/urban"])
def test_other_configs_are_no_scene_presets(name):
    # env.yaml once built an empty arena and td3.yaml failed deep inside: only the
    # files of configs/scenes/ are scene presets, and the error lists them.
    with pytest.raises(ConfigError) as e:
        scene_config(name)
    assert str(e.value) == (f"unknown preset {name!r} (scene presets: forest, open, rural, "
                            "urban, urban_traffic; or a path to a .yaml file)")
