"""Tests for uavjax.raycast against MuJoCo's C ray caster and closed forms."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavjax import raycast, scenes, sensors

MAX_RANGE = 50.0


def make_scene(box_center=(), box_half=(), cyl_center=(), cyl_radius=(),
               cyl_height=(), box_valid=None, cyl_valid=None) -> scenes.Scene:
    """A Scene from plain lists (``scenes.scene_from_arrays``), optional masks."""
    s = scenes.scene_from_arrays(box_center, box_half, cyl_center, cyl_radius,
                                 cyl_height, start=(0.0, 0.0, 0.0))
    if box_valid is not None:
        s = s.replace(box_valid=jnp.asarray(box_valid, bool))
    if cyl_valid is not None:
        s = s.replace(cyl_valid=jnp.asarray(cyl_valid, bool))
    return s


def random_scene(
    rng: np.random.Generator, kb: int = 8, kc: int = 8, extent: float = 25.0
) -> scenes.Scene:
    half = rng.uniform(0.3, 5.0, (kb, 3))
    center = np.c_[
        rng.uniform(-extent, extent, (kb, 2)), rng.uniform(-2.0, 12.0, kb)
    ]  # some boxes cut the ground
    cyl_h = rng.uniform(1.0, 20.0, kc)
    return make_scene(
        center,
        half,
        rng.uniform(-extent, extent, (kc, 2)),
        rng.uniform(0.2, 4.0, kc),
        cyl_h,
    )


def mujoco_model(scene: scenes.Scene) -> mujoco.MjModel:
    """The equivalent MjModel: a ground plane, boxes and cylinders on the world body."""
    fmt = functools.partial(np.format_float_positional, unique=True, trim="-")

    def vec(*xs):
        return " ".join(fmt(np.float32(x)) for x in xs)

    geoms = ['<geom type="plane" size="0 0 1"/>']
    for c, h, v in zip(
        np.asarray(scene.box_center),
        np.asarray(scene.box_half),
        np.asarray(scene.box_valid),
        strict=True,
    ):
        if v:
            geoms.append(f'<geom type="box" pos="{vec(*c)}" size="{vec(*h)}"/>')
    for c, r, h, v in zip(
        np.asarray(scene.cyl_center),
        np.asarray(scene.cyl_radius),
        np.asarray(scene.cyl_height),
        np.asarray(scene.cyl_valid),
        strict=True,
    ):
        if v:
            # pos z = height / 2 and half-height size, computed in float64 from the
            # float32 height so the top lies exactly where ours does.
            hh = float(np.float32(h)) / 2
            geoms.append(
                f'<geom type="cylinder" pos="{vec(*c)} {hh!r}" size="{vec(r)} {hh!r}"/>'
            )
    xml = f"<mujoco><worldbody>{''.join(geoms)}</worldbody></mujoco>"
    return mujoco.MjModel.from_xml_string(xml)


def mj_ray_distances(scene, origins, dirs, max_range):
    """Reference distances ``[N, R]`` from ``mujoco.mj_ray`` (float64)."""
    model = mujoco_model(scene)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, np.int32)
    out = np.empty(dirs.shape[:2])
    hit_type = np.full(dirs.shape[:2], -1)
    for i in range(dirs.shape[0]):
        for j in range(dirs.shape[1]):
            # geomgroup None: all groups; flg_static 1: our geoms are on the world body
            # (static); bodyexclude -1: exclude nothing.
            x = mujoco.mj_ray(
                model,
                data,
                origins[i].astype(np.float64),
                dirs[i, j].astype(np.float64),
                None,
                1,
                -1,
                geomid,
            )
            out[i, j] = max_range if x < 0 else min(x, max_range)
            if 0 <= x < max_range:
                hit_type[i, j] = model.geom_type[geomid[0]]
    return out, hit_type


def assert_hits_every_kind(hit_type):
    """A real test: the reference rays hit boxes, cylinders and the ground."""
    for kind in (
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        mujoco.mjtGeom.mjGEOM_PLANE,
    ):
        assert (hit_type == kind).mean() > 0.03, kind


def unit(v):
    v = np.asarray(v, np.float64)
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def random_origins(rng, scene, n, extent=30.0, min_clearance=1e-2):
    """``n`` origins above ground and outside every obstacle."""
    out = []
    clearance = jax.jit(jax.vmap(scenes.point_clearance, (None, 0)))
    while len(out) < n:
        p = np.c_[
            rng.uniform(-extent, extent, (4 * n, 2)), rng.uniform(0.05, 25.0, 4 * n)
        ].astype(np.float32)
        ok = np.asarray(clearance(scene, jnp.asarray(p))) > min_clearance
        out.extend(p[ok])
    return np.asarray(out[:n])


STATIC = (
    "broad_phase",
    "max_boxes",
    "max_cylinders",
    "broad_phase_min_rays",
    "obstacle_loop",
    "unroll",
)
#: Forces the broad phase whatever the number of rays (see BROAD_PHASE_MIN_RAYS).
FORCE = {"broad_phase_min_rays": 0}
cast = jax.jit(raycast.cast_rays_with_overflow, static_argnames=STATIC)
cast_rays = jax.jit(raycast.cast_rays, static_argnames=STATIC)


# --------------------------------------------------------------------- against mj_ray


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_mj_ray(seed):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng)
    origins = random_origins(rng, scene, 300)
    dirs = unit(rng.normal(size=(300, 8, 3)))
    ref, hit_type = mj_ray_distances(scene, origins, dirs, MAX_RANGE)
    assert_hits_every_kind(hit_type)
    for loop in ("scan", "broadcast"):
        ours, _ = cast(
            scene, origins, dirs, MAX_RANGE, broad_phase=False, obstacle_loop=loop
        )
        np.testing.assert_allclose(np.asarray(ours), ref, atol=1e-4, rtol=0)


def test_matches_mj_ray_through_broad_phase():
    rng = np.random.default_rng(7)
    scene = random_scene(rng, kb=24, kc=24, extent=40.0)
    origins = random_origins(rng, scene, 300, extent=40.0)
    dirs = unit(rng.normal(size=(300, 8, 3)))
    max_range = 12.0
    ours, overflow = cast(
        scene, origins, dirs, max_range, max_boxes=6, max_cylinders=6, **FORCE
    )
    ref, hit_type = mj_ray_distances(scene, origins, dirs, max_range)
    assert_hits_every_kind(hit_type)
    ok = ~np.asarray(overflow)
    assert ok.mean() > 0.8
    np.testing.assert_allclose(np.asarray(ours)[ok], ref[ok], atol=1e-4, rtol=0)


def test_matches_mj_ray_axis_aligned_directions():
    rng = np.random.default_rng(3)
    scene = random_scene(rng)
    origins = random_origins(rng, scene, 200)
    axes = np.concatenate([np.eye(3), -np.eye(3)]).astype(np.float32)
    diag = unit([[1, 1, 0], [1, 0, -1], [0, -1, 1], [-1, 1, 0]])
    dirs = np.broadcast_to(np.concatenate([axes, diag]), (200, 10, 3))
    ours, _ = cast(scene, origins, dirs, MAX_RANGE, broad_phase=False)
    ref, hit_type = mj_ray_distances(scene, origins, dirs, MAX_RANGE)
    assert_hits_every_kind(hit_type)
    np.testing.assert_allclose(np.asarray(ours), ref, atol=1e-4, rtol=0)


# ------------------------------------------------------------------ closed-form cases


def test_closed_form_box_cylinder_ground():
    scene = make_scene(
        [[10.0, 0.0, 5.0]], [[1.0, 2.0, 5.0]], [[0.0, 10.0]], [2.0], [6.0]
    )
    origin = np.array([0.0, 0.0, 3.0], np.float32)
    dirs = np.array(
        [[1, 0, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1], [-1, 0, 0]], np.float32
    )
    d = np.asarray(cast_rays(scene, origin, dirs, MAX_RANGE))
    np.testing.assert_allclose(d, [9.0, 8.0, 3.0, MAX_RANGE, MAX_RANGE], atol=1e-6)
    # Over the cylinder, straight down: its top cap at 6 m.
    above = np.array([0.5, 10.5, 9.0], np.float32)
    d = cast_rays(scene, above, np.array([[0, 0, -1.0]], np.float32), 20.0)
    np.testing.assert_allclose(np.asarray(d), [3.0], atol=1e-6)
    # Just outside its footprint: the ground, 9 m down.
    beside = np.array([0.0, 12.01, 9.0], np.float32)
    d = cast_rays(scene, beside, np.array([[0, 0, -1.0]], np.float32), 20.0)
    np.testing.assert_allclose(np.asarray(d), [9.0], atol=1e-6)


def test_origin_below_ground_or_on_it_is_zero():
    scene = make_scene()
    dirs = unit([[1, 0, 0], [0, 0, 1], [0, 0, -1]])
    for z in (0.0, -1.0):
        d = cast_rays(scene, np.array([0, 0, z], np.float32), dirs, 10.0)
        np.testing.assert_array_equal(np.asarray(d), 0.0)


def test_empty_scene_reads_max_range_up():
    d = cast_rays(
        make_scene(),
        np.array([0, 0, 5.0], np.float32),
        unit([[1, 0, 0], [0, 0, 1], [1, 1, 1]]),
        10.0,
    )
    np.testing.assert_array_equal(np.asarray(d), 10.0)


# ------------------------------------------------------------------- property tests

finite = functools.partial(st.floats, allow_nan=False, allow_infinity=False)
AXES = [tuple(float(x) for x in v) for v in np.concatenate([np.eye(3), -np.eye(3)])]


@st.composite
def directions(draw):
    """Unit directions, often with exact zeros (axes, face-parallel) and ±0.0."""
    kind = draw(st.sampled_from(["axis", "plane", "any"]))
    if kind == "axis":
        v = np.array(draw(st.sampled_from(AXES)))
        if draw(st.booleans()):
            v = np.where(v == 0, -0.0, v)
        return v.astype(np.float32)
    v = np.array([draw(finite(-1, 1)) for _ in range(3)], np.float64)
    if kind == "plane":
        v[draw(st.integers(0, 2))] = 0.0
    if np.linalg.norm(v) < 1e-3:
        v = np.array([1.0, 0.0, 0.0])
    return unit(v)


@st.composite
def box_and_inside_point(draw):
    center = np.array(
        [draw(finite(-50, 50)), draw(finite(-50, 50)), draw(finite(0.5, 30))],
        np.float32,
    )
    half = np.array([draw(finite(0.1, 10)) for _ in range(3)], np.float32)
    frac = np.array([draw(finite(-0.95, 0.95)) for _ in range(3)], np.float32)
    return center, half, (center + frac * half).astype(np.float32)


@settings(max_examples=60, deadline=None)
@given(box_and_inside_point(), directions())
def test_origin_inside_box_is_zero(box, direction):
    center, half, point = box
    scene = make_scene([center], [half])
    d = cast_rays(scene, point, direction[None], MAX_RANGE)
    assert float(d[0]) == 0.0


@settings(max_examples=60, deadline=None)
@given(
    finite(-50, 50),
    finite(-50, 50),
    finite(0.2, 5),
    finite(1, 30),
    finite(0, 0.95),
    finite(0, 2 * np.pi),
    finite(0.02, 0.98),
    directions(),
)
def test_origin_inside_cylinder_is_zero(cx, cy, r, h, fr, ang, fz, direction):
    point = np.array(
        [cx + fr * r * np.cos(ang), cy + fr * r * np.sin(ang), fz * h], np.float32
    )
    scene = make_scene(cyl_center=[[cx, cy]], cyl_radius=[r], cyl_height=[h])
    d = cast_rays(scene, point, direction[None], MAX_RANGE)
    assert float(d[0]) == 0.0


def closed_form_axis_hit(center, half, origin, axis, sign):
    """Distance along ``sign · e_axis`` to a box (closed set), or inf: float64."""
    lo, hi = center - half, center + half
    others = [k for k in range(3) if k != axis]
    if not all(lo[k] <= origin[k] <= hi[k] for k in others):
        return np.inf
    t = (lo[axis] - origin[axis]) if sign > 0 else (origin[axis] - hi[axis])
    return t if t >= 0 else np.inf


@settings(max_examples=80, deadline=None)
@given(
    st.integers(0, 2),
    st.sampled_from([-1.0, 1.0]),
    st.lists(st.integers(-8, 8), min_size=3, max_size=3),
    st.lists(st.integers(1, 4), min_size=3, max_size=3),
    st.lists(st.integers(-12, 12), min_size=3, max_size=3),
)
def test_axis_parallel_rays_incl_face_grazing(axis, sign, c, h, o):
    """Rays along an axis; integer coordinates put origins exactly on face planes."""
    center = np.array(c, np.float64) + np.array([0, 0, 20.0])
    half = np.array(h, np.float64)
    origin = np.array(o, np.float64) + np.array([0, 0, 20.0])
    if np.all(np.abs(origin - center) <= half):
        origin[axis] = center[axis] - sign * (half[axis] + 1.0)  # move it outside
    direction = np.zeros(3, np.float32)
    direction[axis] = sign
    scene = make_scene([center], [half])
    d = float(
        cast_rays(scene, origin.astype(np.float32), direction[None], MAX_RANGE)[0]
    )
    expect = closed_form_axis_hit(center, half, origin, axis, sign)
    if axis == 2 and sign < 0:
        expect = min(expect, origin[2])  # the ground
    assert d == pytest.approx(min(expect, MAX_RANGE), abs=1e-5)


@settings(max_examples=40, deadline=None)
@given(st.integers(4, 40), st.integers(4, 80), finite(-0.98, 0.98))
def test_rays_grazing_faces_and_caps(half_8ths, top_4ths, y_frac):
    """A horizontal ray exactly in a face plane (the top face of a box, the top cap of
    a cylinder) touches the closed obstacle; raised by 1 mm it misses. Dyadic sizes keep
    the face planes exactly representable."""
    half, top = half_8ths / 8, top_4ths / 4
    box = make_scene([[10.0, 0.0, top / 2]], [[half, half, top / 2]])
    cyl = make_scene(cyl_center=[[10.0, 0.0]], cyl_radius=[half], cyl_height=[top])
    top32 = float(np.float32(top))
    y = float(np.float32(y_frac * half))
    for scene, near in ((box, 10.0 - half), (cyl, 10.0 - np.sqrt(half**2 - y**2))):
        for dz, hit in ((0.0, True), (1e-3, False)):
            origin = np.array([0.0, y, top32 + dz], np.float32)
            d = float(cast_rays(scene, origin, unit([[1, 0, 0]]), MAX_RANGE)[0])
            assert d == (pytest.approx(near, abs=1e-4) if hit else MAX_RANGE)
    # A ray in the plane of a vertical face of the box (x = const) touches it too.
    origin = np.array([10.0 - half, -30.0, 1.0], np.float32)
    d = float(cast_rays(box, origin, unit([[0, 1, 0]]), MAX_RANGE)[0])
    assert d == pytest.approx(30.0 - half, abs=1e-5)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(finite(-5, 5), finite(-5, 5), finite(0, 10)), min_size=1, max_size=6
    ),
    directions(),
)
def test_zero_size_padding_is_never_hit(points, direction):
    """Invalid zero-size rows, even exactly on the ray or at its origin, are ignored."""
    origin = np.array([0.0, 0.0, 5.0], np.float32)
    pts = np.asarray(points, np.float32)
    pts = np.concatenate([pts, origin[None], origin[None] + 3 * direction[None]])
    n = len(pts)
    scene = make_scene(
        pts,
        np.zeros((n, 3)),
        pts[:, :2],
        np.zeros(n),
        np.zeros(n),
        box_valid=np.zeros(n, bool),
        cyl_valid=np.zeros(n, bool),
    )
    d = float(
        cast_rays(scene, origin, direction[None], MAX_RANGE, broad_phase=False)[0]
    )
    expect = origin[2] / -direction[2] if direction[2] < 0 else MAX_RANGE
    assert d == pytest.approx(min(expect, MAX_RANGE), rel=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.lists(directions(), min_size=4, max_size=4))
def test_never_nan_or_inf(seed, dirs):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, kb=6, kc=6, extent=10.0)
    # Any origin: inside, outside, on faces (integers), below ground.
    origins = np.concatenate(
        [rng.uniform(-12, 12, (4, 3)), rng.integers(-6, 12, (4, 3))]
    ).astype(np.float32)
    d, _ = cast(scene, origins, np.asarray(dirs), MAX_RANGE, broad_phase=False)
    d = np.asarray(d)
    assert np.all(np.isfinite(d)) and np.all((d >= 0) & (d <= MAX_RANGE))


def test_exact_axes_and_zero_components_never_nan():
    scene = random_scene(np.random.default_rng(5), extent=6.0)
    vals = [0.0, -0.0, 1.0, -1.0, 1e-30, -1e-30]
    grid = np.array([[x, y, z] for x in vals for y in vals for z in vals], np.float64)
    norm = np.linalg.norm(grid, axis=-1)
    dirs = (grid[norm > 0.5] / norm[norm > 0.5, None]).astype(np.float32)
    dirs = np.concatenate([dirs, np.zeros((1, 3), np.float32)])  # even a zero vector
    origins = np.array([[0, 0, 5], [1, 1, 1], [0, 0, 0], [3, -2, 0.5]], np.float32)
    for bp in (True, False):
        d = np.asarray(
            cast_rays(
                scene,
                origins,
                dirs,
                MAX_RANGE,
                broad_phase=bp,
                max_boxes=4,
                max_cylinders=4,
                **FORCE,
            )
        )
        assert np.all(np.isfinite(d)) and np.all((d >= 0) & (d <= MAX_RANGE))


# ------------------------------------------------------ broad phase vs brute force


def pad_scene(scene: scenes.Scene, kb: int, kc: int) -> scenes.Scene:
    """Pads with invalid zero-size rows to capacities ``kb``, ``kc`` (one compile)."""

    def pad(x, k):
        return jnp.concatenate([x, jnp.zeros((k - x.shape[0], *x.shape[1:]), x.dtype)])

    return scene.replace(
        box_center=pad(scene.box_center, kb),
        box_half=pad(scene.box_half, kb),
        box_valid=pad(scene.box_valid, kb),
        cyl_center=pad(scene.cyl_center, kc),
        cyl_radius=pad(scene.cyl_radius, kc),
        cyl_height=pad(scene.cyl_height, kc),
        cyl_valid=pad(scene.cyl_valid, kc),
    )


@pytest.fixture(scope="module")
def padded_presets(preset_scenes):
    """The presets (conftest's session fixture) padded to one shape: one compile."""
    kb = max(s.num_boxes for s in preset_scenes.values())
    kc = max(s.num_cylinders for s in preset_scenes.values())
    return {name: pad_scene(s, kb, kc) for name, s in preset_scenes.items()}


@pytest.mark.parametrize("name", scenes.PRESETS)
def test_broad_phase_equals_brute_force_on_presets(name, padded_presets):
    cfg = sensors.SensorConfig()
    scene = padded_presets[name]
    rng = np.random.default_rng(11)
    n = 96
    pos = np.c_[rng.uniform(-600, 600, (n, 2)), rng.uniform(0.5, 40, n)]
    pos[:8] = np.asarray(scene.start)  # the start and near it
    pos[1:8, :2] += rng.uniform(-40, 40, (7, 2))
    ang = rng.uniform(0, 2 * np.pi, n)
    heading = jnp.asarray(np.c_[np.cos(ang), np.sin(ang), np.zeros(n)], jnp.float32)
    pos = jnp.asarray(pos, jnp.float32)
    m = 24  # depth layout: 24 positions x 2304 rays
    layouts = [
        (pos, sensors.sensor_directions(heading), cfg.range),
        (
            pos[:m],
            sensors.camera_directions(heading[:m], cfg).reshape(m, -1, 3),
            cfg.depth_ray_range,
        ),
    ]
    for pos, dirs, max_range in layouts:
        fast, overflow = cast(scene, pos, dirs, max_range, **FORCE)
        slow, _ = cast(scene, pos, dirs, max_range, broad_phase=False)
        assert not np.any(np.asarray(overflow))
        np.testing.assert_array_equal(np.asarray(fast), np.asarray(slow))
        assert np.asarray(fast).min() < max_range  # something was in view


def test_overflow_flag_when_capacity_too_small():
    rng = np.random.default_rng(2)
    scene = random_scene(rng, kb=20, kc=20, extent=5.0)
    origin = np.array([0.0, 0.0, 30.0], np.float32)
    _, overflow = cast(
        scene, origin, unit([[0, 0, -1]]), 60.0, **FORCE, max_boxes=4, max_cylinders=4
    )
    assert bool(overflow)
    _, overflow = cast(scene, origin, unit([[0, 0, -1]]), 60.0, broad_phase=False)
    assert not bool(overflow)


def test_few_rays_skip_the_broad_phase():
    """Below BROAD_PHASE_MIN_RAYS rays per origin the default casts by brute force: the
    same answers, and no overflow even with a capacity far too small."""
    rng = np.random.default_rng(6)
    scene = random_scene(rng, kb=20, kc=20, extent=8.0)
    origins = random_origins(rng, scene, 16, extent=8.0)
    few = unit(rng.normal(size=(16, raycast.BROAD_PHASE_MIN_RAYS - 1, 3)))
    auto, overflow = cast(scene, origins, few, 40.0, max_boxes=2, max_cylinders=2)
    brute, _ = cast(scene, origins, few, 40.0, broad_phase=False)
    np.testing.assert_array_equal(np.asarray(auto), np.asarray(brute))
    assert not np.any(np.asarray(overflow))
    many = unit(rng.normal(size=(16, raycast.BROAD_PHASE_MIN_RAYS, 3)))
    _, overflow = cast(scene, origins, many, 40.0, max_boxes=2, max_cylinders=2)
    assert np.all(np.asarray(overflow))


# ------------------------------------------------------ batching, vmap, recompiles


def test_broadcasting_and_vmap_equal_a_python_loop():
    rng = np.random.default_rng(4)
    scene = random_scene(rng)
    origins = random_origins(rng, scene, 6)
    dirs = unit(rng.normal(size=(6, 5, 3)))
    # Equal up to float rounding: batched and single programs fuse differently.
    close = functools.partial(np.testing.assert_allclose, rtol=1e-6, atol=1e-5)

    def one(o, d):
        return np.asarray(cast_rays(scene, o, d, MAX_RANGE))

    loop = np.stack([one(o, d) for o, d in zip(origins, dirs, strict=True)])
    assert (loop < MAX_RANGE).any()
    close(np.asarray(cast_rays(scene, origins, dirs, MAX_RANGE)), loop)
    vmapped = jax.jit(jax.vmap(raycast.cast_rays, (None, 0, 0, None)))(
        scene, origins, dirs, MAX_RANGE
    )
    close(np.asarray(vmapped), loop)
    # Shared directions [R, 3] for all origins; one origin with many direction sets;
    # and a 2-D batch [A, 1, 3] x [B, R, 3] -> [A, B, R].
    close(
        np.asarray(cast_rays(scene, origins, dirs[0], MAX_RANGE)),
        np.stack([one(o, dirs[0]) for o in origins]),
    )
    close(
        np.asarray(cast_rays(scene, origins[0], dirs, MAX_RANGE)),
        np.stack([one(origins[0], d) for d in dirs]),
    )
    grid = cast_rays(scene, origins[:, None], dirs[:3], MAX_RANGE)
    assert grid.shape == (6, 3, 5)
    close(
        np.asarray(grid),
        np.stack([np.stack([one(o, d) for d in dirs[:3]]) for o in origins]),
    )


def test_vmap_over_scenes_equals_loop():
    rng = np.random.default_rng(8)
    batch = [random_scene(rng) for _ in range(3)]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *batch)
    origin = np.array([0.0, 0.0, 30.0], np.float32)
    dirs = unit(rng.normal(size=(16, 3)) + [0, 0, -1.5])

    def f(s):
        return raycast.cast_rays(
            s, origin, dirs, 60.0, max_boxes=4, max_cylinders=4, **FORCE
        )

    out = jax.jit(jax.vmap(f))(stacked)
    loop = np.stack([np.asarray(jax.jit(f)(s)) for s in batch])
    np.testing.assert_allclose(np.asarray(out), loop, rtol=1e-6, atol=1e-5)


def test_shape_errors():
    scene = make_scene()
    with pytest.raises(ValueError, match="origins"):
        raycast.cast_rays(scene, np.zeros(2), np.zeros((4, 3)), 1.0)
    with pytest.raises(ValueError, match="dirs"):
        raycast.cast_rays(scene, np.zeros(3), np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="obstacle_loop"):
        raycast.cast_rays(
            scene, np.zeros(3), np.zeros((1, 3)), 1.0, obstacle_loop="loop"
        )


def test_second_call_does_not_recompile():
    traces = []

    @jax.jit
    def f(scene, origins, dirs):
        traces.append(1)
        return raycast.cast_rays(scene, origins, dirs, 30.0)

    rng = np.random.default_rng(9)
    dirs = unit(rng.normal(size=(4, 12, 3)))
    f(random_scene(rng), np.zeros((4, 3), np.float32), dirs).block_until_ready()
    f(random_scene(rng), np.ones((4, 3), np.float32), dirs).block_until_ready()
    assert len(traces) == 1
    assert f._cache_size() == 1
