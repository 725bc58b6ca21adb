import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavjax.collision import swept_sphere
from uavjax.scenes import PRESETS, scene_from_arrays

R = 0.5


def one_scene(boxes=(), cyls=(), pad=3):
    """A Scene with the given boxes (centre, half) and cylinders (xy, r, h), padded."""
    return scene_from_arrays(
        [c for c, _ in boxes], [h for _, h in boxes], [xy for xy, _, _ in cyls],
        [r for _, r, _ in cyls], [h for _, _, h in cyls], num_boxes=len(boxes) + pad,
        num_cylinders=len(cyls) + pad)


sweep = jax.jit(
    swept_sphere, static_argnames=("broad_phase", "max_boxes", "max_cylinders")
)


def test_no_tunnelling_through_thin_wall_at_full_speed():
    # A 0.2 m thick wall; 10 m/s for a 0.5 s step = 5 m; start and end both clear of it.
    wall = one_scene(boxes=[((5.0, 0.0, 10.0), (0.1, 20.0, 10.0))])
    hit, t = sweep(wall, jnp.array([2.0, 0.0, 10.0]), jnp.array([7.0, 0.0, 10.0]), R)
    assert bool(hit)
    # Closed form: contact when x + r = 4.9.
    np.testing.assert_allclose(float(t), (4.9 - R - 2.0) / 5.0, atol=1e-5)
    thin = one_scene(cyls=[((5.0, 0.0), 0.1, 20.0)])
    hit, t = sweep(thin, jnp.array([2.0, 0.0, 10.0]), jnp.array([7.0, 0.0, 10.0]), R)
    assert bool(hit)
    np.testing.assert_allclose(float(t), (4.9 - R - 2.0) / 5.0, atol=1e-5)


@pytest.mark.parametrize("offset, expect", [(0.59, True), (0.61, False)])
def test_box_edge_pass_closed_form(offset, expect):
    # Wall face at y = 5; passing at y = 5 + offset touches iff offset ≤ r.
    wall = one_scene(boxes=[((5.0, 0.0, 10.0), (0.1, 5.0, 10.0))])
    y = 5.0 + offset - 0.1  # centre line distance to the box edge is offset - 0.1
    hit, _ = sweep(wall, jnp.array([2.0, y, 10.0]), jnp.array([8.0, y, 10.0]), R)
    assert bool(hit) == (offset - 0.1 <= R)
    assert bool(hit) == expect


@pytest.mark.parametrize("lateral", [2.4, 2.6])
def test_cylinder_side_pass_closed_form(lateral):
    tree = one_scene(cyls=[((5.0, 0.0), 2.0, 15.0)])
    hit, t = sweep(
        tree, jnp.array([0.0, lateral, 5.0]), jnp.array([10.0, lateral, 5.0]), R
    )
    assert bool(hit) == (lateral <= 2.0 + R)
    if lateral < 2.5:
        # First contact: horizontal distance to the axis equals 2.5.
        x = 5.0 - np.sqrt(2.5**2 - lateral**2)
        np.testing.assert_allclose(float(t), x / 10.0, atol=1e-5)


def test_over_the_top_and_ground():
    tree = one_scene(cyls=[((5.0, 0.0), 2.0, 15.0)])
    hit, _ = sweep(tree, jnp.array([0.0, 0.0, 15.6]), jnp.array([10.0, 0.0, 15.6]), R)
    assert not bool(hit)
    hit, _ = sweep(tree, jnp.array([0.0, 0.0, 15.4]), jnp.array([10.0, 0.0, 15.4]), R)
    assert bool(hit)
    empty = one_scene()
    hit, t = sweep(empty, jnp.array([0.0, 0.0, 2.0]), jnp.array([0.0, 0.0, -1.0]), R)
    assert bool(hit)
    np.testing.assert_allclose(float(t), 1.5 / 3.0, atol=1e-6)
    hit, t = sweep(empty, jnp.array([0.0, 0.0, 0.2]), jnp.array([3.0, 0.0, 5.0]), R)
    assert bool(hit) and float(t) == 0.0
    hit, t = sweep(empty, jnp.array([0.0, 0.0, 5.0]), jnp.array([3.0, 0.0, 5.0]), R)
    assert not bool(hit) and float(t) == 1.0


def test_start_inside_and_zero_length_segment():
    box = one_scene(boxes=[((0.0, 0.0, 5.0), (2.0, 2.0, 5.0))])
    p = jnp.array([0.0, 0.0, 3.0])
    hit, t = sweep(box, p, p, R)
    assert bool(hit) and float(t) == 0.0
    q = jnp.array([10.0, 10.0, 3.0])
    hit, t = sweep(box, q, q, R)
    assert not bool(hit) and np.isfinite(float(t))


def np_sdf(scene, p):
    s = jax.device_get(scene)
    out = [p[2]]
    for c, h, v in zip(s.box_center, s.box_half, s.box_valid, strict=True):
        if v:
            q = np.abs(p - c) - h
            out.append(np.linalg.norm(np.maximum(q, 0)) + min(q.max(), 0))
    for c, r, hh, v in zip(
        s.cyl_center, s.cyl_radius, s.cyl_height, s.cyl_valid, strict=True
    ):
        if v:
            radial = np.hypot(*(p[:2] - c)) - r
            axial = abs(p[2] - hh / 2) - hh / 2
            out.append(
                np.hypot(max(radial, 0), max(axial, 0)) + min(max(radial, axial), 0)
            )
    return min(out)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-8, 8), min_size=6, max_size=6), st.integers(0, 2**31 - 1))
def test_random_segments_against_dense_sampling(coords, seed):
    rng = np.random.default_rng(seed)
    scene = one_scene(
        boxes=[
            (rng.uniform([-5, -5, 2], [5, 5, 6]), rng.uniform(0.1, 2.0, 3))
            for _ in range(2)
        ],
        cyls=[(rng.uniform(-5, 5, 2), rng.uniform(0.1, 2.0), rng.uniform(1, 8))],
    )
    p0 = np.array(coords[:3]) + [0, 0, 9]
    p1 = np.array(coords[3:]) + [0, 0, 9]
    ts = np.linspace(0, 1, 801)
    d = np.array([np_sdf(scene, p0 + t * (p1 - p0)) for t in ts])
    hit, t_hit = sweep(
        scene,
        jnp.asarray(p0, jnp.float32),
        jnp.asarray(p1, jnp.float32),
        R,
        broad_phase=False,
    )
    step = np.linalg.norm(p1 - p0) / 800
    if d.min() < R - step - 1e-3:
        assert bool(hit)
        first = ts[np.argmax(d <= R)]
        assert abs(float(t_hit) - first) <= 1.5 / 800 + 1e-4
    elif d.min() > R + 1e-3:
        # Dense sampling brackets the true minimum within one step of the segment.
        if d.min() > R + step:
            assert not bool(hit)
    assert np.isfinite(float(t_hit))


@pytest.mark.parametrize("name", PRESETS)
def test_broad_phase_equals_brute_force_on_presets(name, preset_scenes):
    s = preset_scenes[name]
    rng = np.random.default_rng(2)
    p0 = rng.uniform([-600, -600, 1], [600, 600, 40], size=(400, 3))
    v = rng.normal(size=(400, 3))
    p1 = p0 + 5.0 * v / np.linalg.norm(v, axis=-1, keepdims=True)
    p0, p1 = jnp.asarray(p0, jnp.float32), jnp.asarray(p1, jnp.float32)

    def run(broad):
        fn = jax.vmap(lambda a, b: swept_sphere(s, a, b, R, broad_phase=broad))
        return jax.jit(fn)(p0, p1)

    hb, tb = run(True)
    hf, tf = run(False)
    np.testing.assert_array_equal(np.asarray(hb), np.asarray(hf))
    np.testing.assert_allclose(np.asarray(tb), np.asarray(tf), atol=1e-6)
    assert 0 < int(hb.sum()) < 400


def test_vmap_equals_loop_and_no_nan(urban_scene):
    rng = np.random.default_rng(4)
    p0 = jnp.asarray(rng.uniform([-100, -100, 1], [100, 100, 30], (6, 3)), jnp.float32)
    p1 = p0 + jnp.asarray(rng.normal(size=(6, 3)) * 4, jnp.float32)
    hb, tb = jax.vmap(swept_sphere, (None, 0, 0, None))(urban_scene, p0, p1, R)
    for i in range(6):
        h, t = sweep(urban_scene, p0[i], p1[i], R)
        assert bool(h) == bool(hb[i])
        assert float(t) == pytest.approx(float(tb[i]), abs=1e-7)
    assert np.all(np.isfinite(np.asarray(tb)))
