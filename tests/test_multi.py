"""Several UAVs per world (uavjax.multi, uavjax.spheres, uavjax.fleet).

References: ``mujoco.mj_ray`` against sphere geoms, dense sampling of the relative
motion, hand-made encounters (head-on, crossing, overtaking, passing through between
steps), and the single-UAV env for one UAV per world.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from uavjax import spheres
from uavjax.config import ConfigError
from uavjax.env import build_env, env_config
from uavjax.multi import batch_multi_env, build_multi_env, neighbour_features
from uavjax.wrappers import batch_env

# --------------------------------------------------------------------- ray–sphere


def _mj_ray_spheres(centers, radii, origin, dirs, max_range):
    geoms = "".join(
        f'<geom type="sphere" size="{r}" pos="{c[0]} {c[1]} {c[2]}"/>'
        for c, r in zip(centers, radii, strict=True))
    model = mujoco.MjModel.from_xml_string(
        f"<mujoco><worldbody>{geoms}</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = np.zeros(1, np.int32)
    out = []
    for d in dirs:
        x = mujoco.mj_ray(model, data, origin, d, None, 1, -1, gid)
        out.append(max_range if x < 0 else min(x, max_range))
    return np.array(out)


def test_ray_spheres_match_mj_ray():
    rng = np.random.default_rng(0)
    centers = rng.uniform(-12, 12, (6, 3))
    radii = rng.uniform(0.3, 2.0, 6)
    origin = np.array([0.5, -0.3, 0.2])
    # Aim a third of the rays at sphere centres, so that many hit.
    aim = centers[rng.integers(0, 6, 100)] + rng.normal(0, 0.3, (100, 3)) - origin
    dirs = np.concatenate([aim, rng.normal(size=(200, 3))])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ref = _mj_ray_spheres(centers, radii, origin, dirs, 30.0)
    assert (ref < 30.0).mean() > 0.15
    ours = jax.jit(spheres.ray_spheres)(jnp.asarray(origin, jnp.float32),
                                        jnp.asarray(dirs, jnp.float32),
                                        jnp.asarray(centers, jnp.float32),
                                        jnp.asarray(radii, jnp.float32),
                                        jnp.ones(6, bool), 30.0)
    np.testing.assert_allclose(ours, ref, atol=2e-4)


def test_ray_spheres_inside_invalid_and_behind():
    dirs = jnp.array([[1.0, 0, 0], [-1.0, 0, 0]])
    c = jnp.array([[10.0, 0, 0], [0.2, 0, 0]])
    # inside the second sphere: 0 both ways; ignored, the first one at 9.5 ahead only
    d = spheres.ray_spheres(jnp.zeros(3), dirs, c, 0.5, jnp.array([True, True]), 30.0)
    np.testing.assert_allclose(d, [0.0, 0.0])
    d = spheres.ray_spheres(jnp.zeros(3), dirs, c, 0.5, jnp.array([True, False]), 30.0)
    np.testing.assert_allclose(d, [9.5, 30.0])


# --------------------------------------------------------------------- swept spheres


def _dense_min_distance(p0, p1, n=20001):
    """min over t in [0, 1] of |a(t) − b(t)| by dense sampling (float64)."""
    t = np.linspace(0, 1, n)[:, None]
    a = p0[0] + t * (p1[0] - p0[0])
    b = p0[1] + t * (p1[1] - p0[1])
    gap = np.linalg.norm(a - b, axis=1)
    return gap.min(), t[gap.argmin(), 0]


ENCOUNTERS = {
    # two UAVs at 5 m/s towards each other, 5.5 m apart: they meet within the step
    "head_on": ([[0, 0, 10], [5.5, 0, 10]], [[2.5, 0, 10], [3.0, 0, 10]], True),
    # they swap places in one step: neither end overlaps, they pass through each other
    "pass_through": ([[0, 0, 10], [8, 0, 10]], [[8, 0, 10], [0, 0, 10]], True),
    # crossing paths at right angles, at the crossing at the same time
    "crossing": ([[-3, 0, 10], [0, -3, 10]], [[3, 0, 10], [0, 3, 10]], True),
    # the same paths, the second UAV half a step late: they miss
    "crossing_late": ([[-3, 0, 10], [0, -6, 10]], [[3, 0, 10], [0, 0, 10]], False),
    # overtaking at 5 against 2 m/s (2.5 / 1 m a step), 1.2 m behind: caught
    "overtaking": ([[0, 0, 10], [1.2 + 1.0, 0, 10]], [[2.5, 0, 10], [1.2 + 2.0, 0, 10]],
                   True),
    # overtaking too slowly: 3 m behind, gaining 1.5 m a step
    "overtaking_short": ([[0, 0, 10], [4.0, 0, 10]], [[2.5, 0, 10], [5.0, 0, 10]],
                         False),
    # side by side at the same speed 1.2 m apart: never closer
    "parallel": ([[0, 0, 10], [0, 1.2, 10]], [[5, 0, 10], [5, 1.2, 10]], False),
}


@pytest.mark.parametrize("name", sorted(ENCOUNTERS))
def test_swept_pair_contact_encounters(name):
    p0, p1, expect = ENCOUNTERS[name]
    p0, p1 = np.array(p0, float), np.array(p1, float)
    contact = jax.jit(spheres.swept_pair_contact)(jnp.asarray(p0), jnp.asarray(p1), 0.5,
                                                  jnp.ones(2, bool))
    gap, _ = _dense_min_distance(p0, p1)
    assert (gap < 1.0) == expect  # the reference agrees with the hand-made verdict
    assert bool(contact.hit[0, 1]) == bool(contact.hit[1, 0]) == expect
    assert not contact.hit[0, 0]
    if expect:  # the first contact time against dense sampling of the gap
        t = np.linspace(0, 1, 20001)
        a = p0[0] + t[:, None] * (p1[0] - p0[0])
        b = p0[1] + t[:, None] * (p1[1] - p0[1])
        first = t[np.argmax(np.linalg.norm(a - b, axis=1) <= 1.0)]
        np.testing.assert_allclose(float(contact.time[0, 1]), first, atol=1e-3)


def test_swept_pair_contact_random_against_dense_sampling():
    rng = np.random.default_rng(1)
    m = 12
    p0 = rng.uniform(-3, 3, (m, 3))
    p1 = p0 + rng.uniform(-5, 5, (m, 3))
    valid = rng.random(m) > 0.2
    hit = np.asarray(jax.jit(spheres.swept_pair_contact)(
        jnp.asarray(p0), jnp.asarray(p1), 0.5, jnp.asarray(valid)).hit)
    checked = 0
    for i in range(m):
        for j in range(m):
            if i == j or not (valid[i] and valid[j]):
                assert not hit[i, j]
                continue
            gap, _ = _dense_min_distance(p0[[i, j]], p1[[i, j]])
            if abs(gap - 1.0) > 1e-3:  # away from grazing
                assert hit[i, j] == (gap < 1.0), (i, j, gap)
                checked += hit[i, j]
    assert checked > 3


# --------------------------------------------------------------------- the env

OPEN = {"max_steps": 8}
M, W = 3, 2


@pytest.fixture(scope="module")
def world():
    """Two open worlds of three UAVs observing their 2 nearest neighbours, compiled
    once: ``(batch env, reset, step)``."""
    cfg = env_config("open", {**OPEN, "num_uavs": M, "multi": {"neighbours": 2}})
    b = batch_multi_env(build_multi_env(cfg), W)
    return b, jax.jit(b.reset), jax.jit(b.step)


def _pose(s, rows, p, heading, v=None):
    """``s`` with UAV rows ``rows`` moved to ``p [k, 3]``, facing ``heading``, flying
    (and commanding) ``v [k, 3]`` (default at rest)."""
    v = jnp.zeros_like(p) if v is None else v
    dyn = s.sim.dyn
    dyn = dyn.replace(qpos=dyn.qpos.at[rows, :3].set(p), qvel=dyn.qvel.at[rows, :3].set(v),
                      heading=dyn.heading.at[rows].set(heading))
    info = {**s.info, "position": s.info["position"].at[rows].set(p)}
    return s.replace(sim=s.sim.replace(dyn=dyn, v_cmd=s.sim.v_cmd.at[rows].set(v)),
                     info=info)


def test_world_reset_keeps_uavs_apart(world):
    _, reset, _ = world
    s = reset(jax.random.key(0))
    pos = np.asarray(s.info["position"]).reshape(W, M, 3)
    tgt = np.asarray(s.info["target"]).reshape(W, M, 3)
    for arr in (*pos, *tgt):
        gap = np.linalg.norm(arr[:, None] - arr[None], axis=-1) + 1e3 * np.eye(M)
        assert gap.min() >= 5.0
    assert np.all(np.linalg.norm(pos[..., :2], axis=-1) <= 20.0 + 1e-4)
    assert np.all(pos[..., 2] == 10.0)
    assert not np.allclose(pos[0], pos[1])  # each world draws its own


def test_uavs_see_each_other_and_collide_head_on(world):
    _, reset, step = world
    s = reset(jax.random.key(1))
    p = jnp.array([[0.0, 0, 10], [10.0, 0, 10], [0.0, 80.0, 10]])
    s = _pose(s, jnp.arange(3), p, jnp.array([[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]]))
    nxt = step(s, jnp.zeros((6, 3)))  # at rest: each forward sensor reads the other UAV
    np.testing.assert_allclose(nxt.info["ranges"][:2, 8], 9.5, atol=1e-4)
    np.testing.assert_allclose(nxt.info["ranges"][2, 8], 30.0)
    assert not nxt.done.any()
    # at each other at full speed from 10 m: they meet within the step
    fast = _pose(nxt, jnp.arange(2), p[:2], jnp.array([[1.0, 0, 0], [-1.0, 0, 0]]),
                 jnp.array([[10.0, 0, 0], [-10.0, 0, 0]]))
    out = step(fast, jnp.zeros((6, 3)))
    np.testing.assert_array_equal(out.done, [1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(out.metrics["uav_collided"], [1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(out.metrics["scene_collided"], 0)
    np.testing.assert_array_equal(out.metrics["collided"], [1, 1, 0, 0, 0, 0])
    np.testing.assert_allclose(out.metrics["reward/collision"][:2], -12.0)
    assert out.info["active"].all()  # and both restarted (auto-reset)
    assert np.all(np.asarray(out.sim.steps[:2]) == 0)


# Two UAVs of world 0 flying straight at constant velocity (v_cmd = v, action 0) for one
# 0.5 s step: (p0 [2, 3], v [2, 3], collide?). The gap reference is NumPy dense sampling.
ENV_ENCOUNTERS = {
    # at right angles, both at the crossing after 0.3 s
    "crossing": ([[-3.0, 0, 10], [0, -3, 10]], [[10.0, 0, 0], [0, 10, 0]], True),
    # the same, the second UAV 3 m further back: 2.1 m apart at the closest
    "crossing_late": ([[-3.0, 0, 10], [0, -6, 10]], [[10.0, 0, 0], [0, 10, 0]], False),
    # 10 against 2 m/s, 3 m behind: the gap closes by 4 m within the step
    "overtaking": ([[0.0, 0, 10], [3, 0, 10]], [[10.0, 0, 0], [2, 0, 0]], True),
    # 4 against 2 m/s, 4 m behind: the gap closes by 1 m only
    "overtaking_slow": ([[0.0, 0, 10], [4, 0, 10]], [[4.0, 0, 0], [2, 0, 0]], False),
    # head-on 1.2 m apart sideways: they pass each other
    "head_on_offset": ([[0.0, 0, 10], [8, 1.2, 10]], [[8.0, 0, 0], [-8, 0, 0]], False),
}


@pytest.mark.parametrize("name", sorted(ENV_ENCOUNTERS))
def test_env_uav_encounters(world, name):
    _, reset, step = world
    p0, v, expect = (np.array(x, float) if i < 2 else x
                     for i, x in enumerate(ENV_ENCOUNTERS[name]))
    gap, _ = _dense_min_distance(p0, p0 + 0.5 * v)
    assert (gap < 1.0) == expect  # two 0.5 m spheres
    s = reset(jax.random.key(2))
    far = jnp.array([[0.0, 200.0, 10.0]])  # the third UAV out of the way
    s = _pose(s, jnp.arange(3), jnp.concatenate([jnp.asarray(p0, jnp.float32), far]),
              jnp.array([[1.0, 0, 0]] * 3),
              jnp.concatenate([jnp.asarray(v, jnp.float32), jnp.zeros((1, 3))]))
    out = step(s, jnp.zeros((W * M, 3)))
    hit = [int(expect)] * 2 + [0] * 4
    np.testing.assert_array_equal(out.metrics["uav_collided"], hit)
    np.testing.assert_array_equal(out.metrics["scene_collided"], 0)
    np.testing.assert_array_equal(out.done, hit)
    if not expect:  # flown as commanded: straight, at constant velocity
        np.testing.assert_allclose(out.info["position"][:2], p0 + 0.5 * v, atol=1e-3)


def test_other_uavs_are_spheres_to_the_depth_camera():
    from uavjax.env_stages import DEFAULT_STAGES
    from uavjax.multi import _with_spheres
    from uavjax.scenes import make_scene_fn
    from uavjax.sensors import camera_directions, sensor_directions

    cfg = env_config("open", {"obs": "depth", "sensors": {"depth_width": 12,
                                                           "depth_height": 8}})
    sc = cfg.sensors
    scene = jax.jit(make_scene_fn(cfg.scene))(jax.random.key(0))
    centers = jnp.array([[6.0, 0.4, 10.3], [3.0, -1.5, 9.5], [2.0, 0.0, 10.0]])
    valid = jnp.array([True, True, False])  # the last is ignored (the UAV itself, say)
    ranges, camera = _with_spheres(DEFAULT_STAGES.ranges, DEFAULT_STAGES.camera,
                                   centers, valid, 0.5)
    pos = jnp.array([0.0, 0.0, 10.0])
    for heading in (jnp.array([1.0, 0, 0]), jnp.array([0.8, -0.6, 0])):
        raster, _ = jax.jit(lambda p, h: camera(scene, p, h, sc, None))(pos, heading)
        bare, _ = jax.jit(lambda p, h: DEFAULT_STAGES.camera(scene, p, h, sc, None))(
            pos, heading)
        dirs = np.asarray(camera_directions(heading, sc), float).reshape(-1, 3)
        dist = _np_ray_spheres(np.asarray(pos, float), dirs, np.asarray(centers)[:2],
                               0.5, sc.depth_ray_range)
        planar = np.minimum(dist * (dirs @ np.asarray(heading, float)), sc.depth_max)
        want = np.minimum(np.asarray(bare), (planar / sc.depth_max).reshape(8, 12))
        assert (want < np.asarray(bare) - 1e-3).sum() >= 3  # the spheres are in view
        np.testing.assert_allclose(raster, want, atol=1e-5)
        read = jax.jit(lambda p, h: ranges(scene, p, h, sc, None))(pos, heading)
        near = _np_ray_spheres(np.asarray(pos, float),
                               np.asarray(sensor_directions(heading), float),
                               np.asarray(centers)[:2], 0.5, sc.range)
        bare_ranges = DEFAULT_STAGES.ranges(scene, pos, heading, sc, None)
        np.testing.assert_allclose(read, np.minimum(bare_ranges, near), atol=1e-4)


def test_a_finished_uav_restarts_alone(world):
    _, reset, step = world
    s = reset(jax.random.key(5))
    a = jnp.full((W * M, 3), 0.3, jnp.float32)
    # UAV 1 of world 0 times out on this step; the others fly on as if it had not
    ending = s.replace(sim=s.sim.replace(steps=s.sim.steps.at[1].set(OPEN["max_steps"]
                                                                       - 1)))
    x, y = step(ending, a), step(s, a)
    np.testing.assert_array_equal(x.truncated, [0, 1, 0, 0, 0, 0])
    others = np.arange(W * M) != 1
    for k in ("position", "velocity", "target", "steps", "ranges"):
        np.testing.assert_array_equal(np.asarray(x.info[k])[others],
                                      np.asarray(y.info[k])[others])
    np.testing.assert_array_equal(x.obs[others], y.obs[others])
    np.testing.assert_array_equal(x.info["final_obs"][1], y.obs[1])
    assert int(x.info["steps"][1]) == OPEN["max_steps"]  # the finished episode's record
    assert int(x.sim.steps[1]) == 0 and bool(x.info["active"][1])
    assert not np.allclose(x.info["position"][1], y.info["position"][1])
    gap = np.linalg.norm(np.asarray(x.info["position"])[[0, 2]]
                         - np.asarray(x.info["position"])[1], axis=1)
    assert gap.min() >= 5.0


def _np_ray_spheres(origin, dirs, centers, radius, max_range):
    """Distance along each unit ray to the nearest sphere (NumPy, float64)."""
    out = np.full(len(dirs), max_range)
    for c in centers:
        rel = c - origin
        along = dirs @ rel
        disc = along**2 - (rel @ rel - radius**2)
        t = along - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc >= 0) & (t >= 0)
        out = np.where(hit, np.minimum(out, t), out)
    return np.minimum(out, max_range)


def _tree_rows(tree, rows):
    """Every leaf of ``tree`` at ``rows``, PRNG keys as their data."""
    def leaf(x):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x = jax.random.key_data(x)
        return np.asarray(x)[rows]
    return jax.tree.leaves(jax.tree.map(leaf, tree))


def test_uavs_finishing_together_observe_their_fresh_starts(world):
    from uavjax import sensors
    from uavjax.env_stages import DEFAULT_STAGES

    b, reset, step = world
    s = reset(jax.random.key(7))
    # UAVs 1 and 2 of world 0 time out on the same step; UAV 0 hovers (action 0, at rest)
    a = jnp.full((W * M, 3), 0.3, jnp.float32).at[0].set(0.0)
    steps = s.sim.steps.at[jnp.array([1, 2])].set(OPEN["max_steps"] - 1)
    ending = s.replace(sim=s.sim.replace(steps=steps))
    first = step(ending, a)
    start = np.asarray(first.info["position"])[[1, 2]]
    # Hand-built: UAV 0 waits 6 m straight ahead (+x, the heading at a reset) of where
    # UAV 1 restarts. The restarts are drawn from the same keys, 6 m > separation.
    ahead = jnp.asarray(start[0] + [6.0, 0.0, 0.0], jnp.float32)[None]
    ending = _pose(ending, jnp.array([0]), ahead, jnp.array([[1.0, 0, 0]]))
    x = step(ending, a)
    y = step(_pose(s, jnp.array([0]), ahead, jnp.array([[1.0, 0, 0]])), a)
    np.testing.assert_array_equal(x.truncated, [0, 1, 1, 0, 0, 0])
    np.testing.assert_allclose(np.asarray(x.info["position"])[[1, 2]], start)
    flying = np.array([0, 3, 4, 5])  # untouched by the restarts: as if none had ended
    for u, v in zip(_tree_rows(x.sim, flying), _tree_rows(y.sim, flying), strict=True):
        np.testing.assert_array_equal(u, v)
    np.testing.assert_array_equal(x.obs[flying], y.obs[flying])
    np.testing.assert_array_equal(x.info["position"][flying], y.info["position"][flying])

    cfg = b.env.config
    pos = np.asarray(x.info["position"], float)[:3]
    for j in (1, 2):
        # The reference: a fresh single-UAV reset at that start, bound for that target,
        # from the UAV's key after the step, with the other two UAVs as NumPy spheres.
        tgt = x.info["target"][j]
        single = build_env(
            env_config("open", {**OPEN, "scene": {"start": [float(v) for v in pos[j]]}}),
            stages=DEFAULT_STAGES._replace(target=lambda scene, key, grid, t=tgt: t))
        ref = jax.jit(single.reset)(jax.random.split(ending.sim.key[j])[1])
        np.testing.assert_allclose(ref.info["position"], pos[j], atol=1e-6)
        others = pos[[k for k in range(3) if k != j]]
        dirs = np.asarray(sensors.sensor_directions(ref.info["heading"]), float)
        ranges = np.minimum(np.asarray(ref.info["ranges"], float),
                            _np_ray_spheres(pos[j], dirs, others, cfg.uav_radius, 30.0))
        near = others[np.argsort(np.linalg.norm(others - pos[j], axis=1))]
        blocks = [[1.0, *((o - pos[j]) / 60.0), 0.0, 0.0, 0.0] for o in near
                  if np.linalg.norm(o - pos[j]) <= 60.0]
        blocks += [[0.0] * 7] * (2 - len(blocks))
        want = np.concatenate([ranges / 30.0, np.asarray(ref.obs)[12:],
                               np.ravel(blocks)])
        np.testing.assert_allclose(x.obs[j], want, atol=2e-5)
        np.testing.assert_allclose(x.info["ranges"][j], ranges, atol=5e-4)
        assert np.all(np.asarray(x.info["velocity"])[j] == 0) and int(x.sim.steps[j]) == 0
    np.testing.assert_allclose(x.info["ranges"][1, 8], 5.5, atol=1e-4)  # UAV 0 ahead


def test_swap_task_starts_on_circle_bound_for_antipodes():
    cfg = env_config("open", {**OPEN, "num_uavs": 4,
                              "multi": {"task": "swap", "swap_radius": 50.0}})
    menv = build_multi_env(cfg)
    s = jax.jit(menv.reset)(jax.random.split(jax.random.key(1), 4))
    pos, tgt = np.asarray(s.info["position"]), np.asarray(s.info["target"])
    np.testing.assert_allclose(np.linalg.norm(pos[:, :2], axis=1), 50.0, atol=1e-3)
    np.testing.assert_allclose(tgt, pos * [-1, -1, 1], atol=1e-3)
    angles = np.sort(np.mod(np.arctan2(pos[:, 1], pos[:, 0]) - np.arctan2(
        pos[0, 1], pos[0, 0]), 2 * np.pi))
    np.testing.assert_allclose(angles, [0, np.pi / 2, np.pi, 3 * np.pi / 2], atol=1e-4)


@pytest.mark.slow
def test_one_uav_per_world_is_the_single_env():
    cfg = env_config("open", {**OPEN, "multi": {"start_radius": 0.0}})
    single = batch_env(build_env(cfg), 3)
    multi = batch_multi_env(build_multi_env(cfg), 3)
    key = jax.random.key(3)
    s1, s2 = jax.jit(single.reset)(key), jax.jit(multi.reset)(key)
    step1, step2 = jax.jit(single.step), jax.jit(multi.step)
    actions = jax.random.uniform(jax.random.key(4), (12, 3, 3), minval=-1, maxval=1)
    for a in actions:  # 12 steps: every world times out and restarts once
        s1, s2 = step1(s1, a), step2(s2, a)
        for k in ("done", "truncated"):
            np.testing.assert_array_equal(getattr(s1, k), getattr(s2, k))
        np.testing.assert_allclose(s1.obs, s2.obs, atol=1e-6)
        np.testing.assert_allclose(s1.reward, s2.reward, atol=1e-6)
        for k in ("position", "target", "steps", "episode_return"):
            np.testing.assert_allclose(s1.info[k], s2.info[k], atol=1e-5)


def test_neighbour_features_nearest_first():
    others = jnp.array([[30.0, 0, 0], [5.0, 0, 0], [100.0, 0, 0], [0.0, 0, 0]])
    vel = jnp.array([[1.0, 0, 0], [0.0, 2, 0], [0.0, 0, 0], [0.0, 0, 0]])
    valid = jnp.array([True, True, True, False])  # the last is the UAV itself
    f = neighbour_features(jnp.zeros(3), jnp.zeros(3), others, vel, valid, 3, 60.0,
                           jnp.array([10.0, 10.0, 3.0]))
    f = np.asarray(f).reshape(3, 7)
    np.testing.assert_allclose(f[0], [1, 5 / 60, 0, 0, 0, 0.1, 0])
    np.testing.assert_allclose(f[1], [1, 0.5, 0, 0, 0.05, 0, 0])
    np.testing.assert_allclose(f[2], 0)  # out of range: absent
    menv = build_multi_env(env_config("open", {"num_uavs": 3,
                                                "multi": {"neighbours": 2}}))
    assert menv.obs_size == menv.base.obs_size + 14


@pytest.mark.parametrize("multi, key", [
    ({"start_radius": 3.0}, "multi.start_radius"),
    ({"start_radius": 29.8}, "multi.start_radius"),
    ({"task": "swap", "swap_radius": 5.0}, "multi.swap_radius"),
])
def test_unplaceable_fleets_are_config_errors(multi, key):
    with pytest.raises(ConfigError) as e:
        env_config("open", {"num_uavs": 16, "multi": multi})
    assert str(e.value).startswith(key), str(e.value)
    env_config("open", {"num_uavs": 1, "multi": multi})  # one UAV: nothing to place


def test_what_several_uavs_do_not_support_is_refused():
    with pytest.raises(ConfigError, match="^random_scene"):
        env_config("open", {"num_uavs": 2, "random_scene": True})
    with pytest.raises(ConfigError, match="^num_uavs: .* moving obstacles"):
        env_config("urban_traffic", {"num_uavs": 2})
    with pytest.raises(ConfigError, match="^randomize.enabled"):
        env_config("open", {"num_uavs": 2, "randomize": {"enabled": True}})


def test_train_flags_set_the_fleet():
    from uavjax.cli.train import build_parser, config_from_args

    args = build_parser().parse_intermixed_args(
        ["--scene", "open", "--uavs", "4", "--task", "swap", "--neighbours", "2"])
    cfg = config_from_args(args)
    assert (cfg.env.num_uavs, cfg.env.multi.task, cfg.env.multi.neighbours) == (
        4, "swap", 2)
    for argv, msg in ((["--uavs", "0"], "--uavs: must be >= 1"),
                      (["--uavs", "200"], "env.multi.start_radius:")):
        with pytest.raises(ConfigError) as e:
            config_from_args(build_parser().parse_intermixed_args(argv))
        assert str(e.value).startswith(msg), str(e.value)


def test_plot_worlds_draws_every_uav(tmp_path, monkeypatch):
    from matplotlib.colors import to_hex

    from uavjax import plots
    from uavjax.scenes import make_scene

    figs = []
    real_save = plots.save_figure
    monkeypatch.setattr(plots, "save_figure",
                        lambda fig, out, dpi: (figs.append(fig), real_save(fig, out, dpi))[1])
    scene = make_scene("rural", jax.random.key(0))
    # Two worlds of three UAVs flying straight lines, world major; UAV 1 of world 0
    # stops after 6 of 10 steps (frozen), in a collision with another UAV.
    t = np.linspace(0, 1, 11)[:, None, None]
    start = np.array([[0.0, 0, 10], [10, 0, 10], [0, 10, 10]] * 2)
    start[3:] += [40.0, 0, 0]
    end = start + np.array([[100.0, 0, 0], [0, 90, 0], [-50, 0, 0]] * 2)
    pos = start + t * (end - start)
    pos[7:, 1] = pos[6, 1]
    outcome = np.array([0, 1, 3, 0, 0, 2])
    uav = np.array([False, True, False, False, False, False])
    out = plots.plot_worlds(scene, pos, end, outcome, 3, tmp_path / "w.png",
                            uav_collision=uav)
    assert out.stat().st_size > 10_000
    panels = [ax for ax in figs[0].axes if ax.get_lines()]
    assert len(panels) == 2  # one per world
    for w, ax in enumerate(panels):
        lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("UAV")]
        assert [ln.get_label() for ln in lines] == ["UAV 0", "UAV 1", "UAV 2"]
        assert len({to_hex(ln.get_color()) for ln in lines}) == 3  # one colour each
        for i, ln in enumerate(lines):
            steps = 6 if (w, i) == (0, 1) else 10
            np.testing.assert_allclose(ln.get_xydata(), pos[: steps + 1, 3 * w + i, :2])
        marks = {g: [c for c in ax.collections if c.get_gid() == g]
                 for g in ("start", "target", "end", "uav_collision")}
        np.testing.assert_allclose(np.concatenate([c.get_offsets() for c in marks["start"]]),
                                   pos[0, 3 * w: 3 * w + 3, :2])
        np.testing.assert_allclose(np.concatenate([c.get_offsets() for c in marks["target"]]),
                                   end[3 * w: 3 * w + 3, :2])
        assert len(marks["uav_collision"]) == int(uav[3 * w: 3 * w + 3].sum())
        assert len(marks["end"]) == 3
    # the same UAV index has the same colour in every world
    assert [to_hex(ln.get_color()) for ln in panels[0].get_lines()[:3]] == [
        to_hex(ln.get_color()) for ln in panels[1].get_lines()[:3]]
    with pytest.raises(ValueError, match="do not match 6 UAVs"):
        plots.plot_worlds(scene, pos, end[:2], outcome[:2], 3, tmp_path / "x.png")
    with pytest.raises(ValueError, match="not whole worlds of 4"):
        plots.plot_worlds(scene, pos, end, outcome, 4, tmp_path / "x.png")


# --------------------------------------------------------------------- training logs


def _chunk_out(uav):
    """A hand-made chunk of 2 iterations × 4 UAV rows: 5 episodes end — a success, two
    collisions with another UAV, one with the scene, a time-out."""
    f = np.zeros((2, 4), bool)
    out = {k: f.copy() for k in ("finished", "arrived", "collided", "out_of_range",
                                 "timeout", "uav_collided")}
    out["finished"][0, [0, 1]] = out["finished"][1, [0, 2, 3]] = True
    out["arrived"][0, 0] = True
    out["collided"][0, 1] = out["collided"][1, 0] = out["collided"][1, 2] = True
    out["uav_collided"][0, 1] = out["uav_collided"][1, 2] = True
    out["uav_collided"][1, 1] = True  # not a finished row: not counted
    out["timeout"][1, 3] = True
    out.update(episode_return=np.arange(8.0).reshape(2, 4),
               episode_steps=np.full((2, 4), 7), learning=np.zeros(2, bool), losses={}, reward_terms={},
               avoiding=np.zeros(2), nonfinite_action=np.zeros(2),
               broadphase_overflow=np.zeros(2))
    if not uav:
        del out["uav_collided"]
    return out


@pytest.mark.parametrize("uavs", [1, 4])
def test_training_logs_report_uav_collisions_apart(uavs, tmp_path):
    from uavjax.cli.train import build_parser, config_from_args
    from uavjax.pipeline import train_run

    cfg = config_from_args(build_parser().parse_intermixed_args(
        ["--scene", "open", "--uavs", str(uavs), "train.chunk_iters=2"]))
    logs = train_run.RunLogs(tmp_path, True, train_run.episode_fields(cfg))
    counters = {"chunk": 1, "episodes": 0, "ma": None}
    stats, rates = train_run.chunk_stats(_chunk_out(uavs > 1), counters, cfg, logs, 0,
                                         8, 1.0, 1.0)
    logs.close()
    rows = [r.split(",") for r in (tmp_path / "episodes.csv").read_text().splitlines()]
    assert stats["chunk_episodes"] == 5 and len(rows) == 6
    assert [r[6] for r in rows[1:]] == ["success", "collision", "collision", "collision",
                                        "timeout"]
    assert stats["rate/collision"] == pytest.approx(0.6)
    line = train_run.summary_line(stats, rates)
    if uavs == 1:  # the single-UAV logs as they were
        assert rows[0] == list(train_run.EPISODE_FIELDS)
        assert not any("uav" in k for k in stats) and "UAV" not in line
        return
    assert rows[0] == [*train_run.EPISODE_FIELDS, "uav_collision"]
    assert [r[7] for r in rows[1:]] == ["0", "1", "0", "1", "0"]
    assert stats["rate/uav_collision"] == pytest.approx(0.4)
    assert stats["rate/scene_collision"] == pytest.approx(0.2)
    assert "collision  0.60 (UAV  0.40)" in line
    csv_rows = (tmp_path / "episodes.csv").read_text().splitlines()
    train_run.truncate_logs(tmp_path, 1)  # a resume at chunk 1 keeps the wider rows
    assert (tmp_path / "episodes.csv").read_text().splitlines() == csv_rows
    train_run.truncate_logs(tmp_path, 0)
    assert (tmp_path / "episodes.csv").read_text().splitlines() == csv_rows[:1]


@pytest.mark.slow
def test_train_then_evaluate_several_uavs(tmp_path, monkeypatch):
    """``--uavs 3`` end to end: the logs report UAV-UAV collisions apart, the evaluation
    too, and its trajectories.png draws every UAV of each world."""
    import contextlib
    import csv
    import io
    import json

    from uavjax import plots
    from uavjax.cli import evaluate, train

    d = tmp_path / "run"
    # Random actions (all warm-up, no learning) and 4 m UAVs 8.5 m apart: some meet
    # within 10 steps (2 of the 12 episodes of this seed).
    assert train.main([
        "--scene", "open", "--uavs", "3", "--num-envs", "2", "--no-progress",
        "train.chunk_iters=5", "train.warmup_steps=1000", "train.eval_trials=3",
        "train.select_every=0", "train.checkpoint_every=100", "train.buffer_capacity=600",
        "train.updates_per_iter=0", "agent.batch_size=16", "agent.actor_hidden=[8]",
        "agent.critic_hidden=[8]", "env.max_steps=10", "--total-episodes", "12",
        "env.uav_radius=4.0", "env.multi.separation=8.5", "env.multi.start_radius=11.0",
        "--run-dir", str(d)]) == 0
    with (d / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    uav = np.array([int(r["uav_collision"]) for r in rows])
    hit = np.array([r["outcome"] == "collision" for r in rows])
    assert uav.sum() >= 1 and np.all(hit[uav == 1])
    lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    ends = [x for x in lines if x["chunk_episodes"]]
    assert sum(round(x["rate/uav_collision"] * x["chunk_episodes"]) for x in ends) == (
        uav.sum())
    assert sum(round(x["rate/scene_collision"] * x["chunk_episodes"]) for x in ends) == (
        (hit & (uav == 0)).sum())

    figs = []
    real_save = plots.save_figure
    monkeypatch.setattr(plots, "save_figure",
                        lambda fig, out, dpi: (figs.append(fig), real_save(fig, out, dpi))[1])
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        # the training's own evaluation trials: the same program (compile cache)
        assert evaluate.main([str(d), "--trials", "3", "--out", str(tmp_path / "ev")]) == 0
    assert "(UAV-UAV " in buf.getvalue()
    ev = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    trials = [json.loads(x) for x in
              (tmp_path / "ev" / "trials.jsonl").read_text().splitlines()]
    assert len(trials) == 3
    assert ev["uav_collision_rate"] == pytest.approx(
        np.mean([t["uav_collision"] for t in trials]))
    assert "UAV-UAV collision" in (tmp_path / "ev" / "evaluation.md").read_text()
    traj = [f for f in figs if any(ln.get_label() == "UAV 0" for ax in f.axes
                                   for ln in ax.get_lines())]
    (fig,) = traj
    panels = [ax for ax in fig.axes if ax.get_lines()]
    assert [[ln.get_label() for ln in ax.get_lines()] for ax in panels] == [
        ["UAV 0", "UAV 1", "UAV 2"]]  # one world of three UAVs
