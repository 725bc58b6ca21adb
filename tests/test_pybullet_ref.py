"""The PyBullet reference env against uavjax: Bullet's ``rayTestBatch`` as an
independent ray caster for ``cast_rays`` and the sensors, and the same motion, rewards
and episode ends."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("pybullet")

from uavjax import sensors as sensors_lib  # noqa: E402
from uavjax.config import ConfigError  # noqa: E402
from uavjax.env import make_env  # noqa: E402
from uavjax.pybullet_ref import PyBulletUAVEnv  # noqa: E402
from uavjax.raycast import cast_rays  # noqa: E402

#: Bullet rounds box edges and cylinder rims with its collision margin (0.04 m).
BULLET_MARGIN = 0.04
TOL = 1e-3  # m


@pytest.fixture(scope="module")
def worlds(preset_scenes):
    """{scene: PyBulletUAVEnv} holding the urban and forest preset scenes."""
    envs = {name: PyBulletUAVEnv(name, geometry=preset_scenes[name])
            for name in ("urban", "forest")}
    yield envs
    for env in envs.values():
        env.close()


def _excused(geom, origins, dirs, dist, max_range):
    """Rays whose uavjax hit Bullet approximates (module doc of uavjax.pybullet_ref):
    ``edge`` — within the margin of a box edge or a cylinder rim (top, or at the ground);
    ``side`` — on a cylinder side, with the cosine of incidence ``[R]``."""
    hit = dist < max_range - 1e-4
    q = origins + dist[:, None] * dirs
    edge = np.zeros(len(q), bool)
    side = np.zeros(len(q), bool)
    cos = np.ones(len(q))
    w = BULLET_MARGIN + 0.01
    for i in np.flatnonzero(hit):
        gap = np.abs(q[i] - geom["box_center"]) - geom["box_half"]  # [Kb, 3]
        near_box = np.all(gap < w, -1)
        if np.any(np.sum(gap[near_box] > -w, -1) >= 2):
            edge[i] = True
        rel = q[i, :2] - geom["cyl_center"]
        radial = np.linalg.norm(rel, axis=-1) - geom["cyl_radius"]
        on_side = (np.abs(radial) < w) & (q[i, 2] < geom["cyl_height"] + w)
        if np.any(on_side & ((np.abs(q[i, 2] - geom["cyl_height"]) < w)
                             | (q[i, 2] < w))):
            edge[i] = True
        if np.any(on_side):
            j = np.flatnonzero(on_side)[np.argmin(np.abs(radial[on_side]))]
            normal = rel[j] / np.linalg.norm(rel[j])
            side[i] = True
            cos[i] = abs(float(dirs[i, :2] @ normal))
    return edge, side, cos


def _check_rays(env, origins, dirs, ours, max_range):
    """Bullet's distances against ours, ray by ray, with Bullet's own limits excused."""
    pb = env.cast(origins, dirs, max_range)
    err = np.abs(pb - ours)
    edge, side, cos = _excused(env.geometry, origins, dirs, ours, max_range)
    strict = ~edge & ~side
    assert strict.sum() > 0.9 * len(err)
    assert err[strict].max() <= TOL, (err[strict].max(), np.argmax(err * strict))
    # A cylinder side: Bullet's convex cast stops within ~1 mm of the surface.
    assert np.all(err[side & ~edge] * cos[side & ~edge] <= TOL)
    assert edge.mean() < 0.01
    assert err.max() <= BULLET_MARGIN + 0.01
    assert np.percentile(err[strict], 99) < 1e-4
    return pb


def _outside(env, points):
    return (env._outside_sq(points) > 1e-4) & (points[:, 2] > 1e-2)


@pytest.mark.parametrize("name", ["urban", "forest"])
def test_ray_test_batch_matches_cast_rays(worlds, preset_scenes, name):
    """4000 random rays from random points among the obstacles, 30 m long."""
    env, scene = worlds[name], preset_scenes[name]
    rng = np.random.default_rng(0)
    n = 4000
    o = np.stack([rng.uniform(-300, 300, n), rng.uniform(-300, 300, n),
                  rng.uniform(0.3, 30.0, n)], -1)
    o = o[_outside(env, o)]
    d = rng.normal(size=o.shape)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o32, d32 = o.astype(np.float32), d.astype(np.float32)
    ours = np.asarray(jax.jit(lambda a, b: cast_rays(scene, a, b[:, None], 30.0)[:, 0])(
        o32, d32), np.float64)
    hits = ours < 30.0 - 1e-4
    assert hits.mean() > 0.2  # the test sees obstacles, not just empty sky
    _check_rays(env, o32.astype(np.float64), d32.astype(np.float64), ours, 30.0)


def test_sensors_and_depth_raster_match(worlds, preset_scenes):
    """The 12 range sensors and the 48 × 48 depth raster at UAV poses in the street grid."""
    env, scene = worlds["urban"], preset_scenes["urban"]
    cfg = env.config.sensors
    rng = np.random.default_rng(1)
    poses = []
    while len(poses) < 40:
        p = np.array([rng.uniform(-250, 250), rng.uniform(-250, 250),
                      rng.uniform(1.0, 30.0)])
        if _outside(env, p[None])[0] and env._outside_sq(p[None])[0] < 20.0**2:
            poses.append(p)  # within 20 m of a building
    pos = np.asarray(poses, np.float32)
    yaw = rng.uniform(-np.pi, np.pi, len(pos))
    heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1).astype(
        np.float32)
    ours_dirs = np.asarray(sensors_lib.sensor_directions(heading))
    pb_dirs = np.stack([env.sensor_directions(h) for h in heading])
    np.testing.assert_allclose(pb_dirs, ours_dirs, atol=1e-6)
    ours = np.asarray(jax.jit(jax.vmap(
        lambda p, h: sensors_lib.range_readings(scene, p, h, cfg)[0]))(pos, heading))
    _check_rays(env, np.repeat(pos, 12, 0).astype(np.float64),
                ours_dirs.reshape(-1, 3).astype(np.float64),
                ours.reshape(-1).astype(np.float64), cfg.range)
    # Depth: the same pixel rays, compared in metres of planar depth.
    cam = np.asarray(sensors_lib.camera_directions(heading[:8], cfg)).reshape(8, -1, 3)
    np.testing.assert_allclose(np.stack([env.camera_directions(h) for h in heading[:8]]),
                               cam, atol=1e-6)
    raster = jax.jit(jax.vmap(lambda p, h: sensors_lib.depth_raster(scene, p, h, cfg)))
    ours_depth = np.asarray(raster(pos[:8], heading[:8])) * cfg.depth_max
    pb_depth = np.stack([env.depth_raster(p, h) for p, h in
                         zip(pos[:8].astype(np.float64), heading[:8], strict=True)])
    pb_depth = pb_depth * cfg.depth_max
    err = np.abs(pb_depth - ours_depth)
    assert (ours_depth < cfg.depth_max - 1e-3).mean() > 0.2  # buildings in view
    assert np.mean(err <= TOL) > 0.99
    assert err.max() <= BULLET_MARGIN + 0.01


def test_episodes_match_the_uavjax_env(worlds, preset_scenes):
    """Same target and actions: same path (the closed-form servo = MJX's implicit
    step), observations, rewards and episode ends, step for step."""
    env = make_env("urban", obs="sensors")
    pb = worlds["urban"]
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    rng = np.random.default_rng(2)
    outcomes = []
    for ep in range(6):
        s = reset(jax.random.key(ep))
        obs, info = pb.reset(options={"target": np.asarray(s.info["target"])})
        np.testing.assert_allclose(obs, np.asarray(s.obs), atol=1e-5)
        for t in range(600):
            a = rng.uniform(-1, 1, 3).astype(np.float32)
            a[0] = abs(a[0]) if ep % 2 else -abs(a[0])
            s = step(s, jnp.asarray(a))
            obs, reward, term, trunc, info = pb.step(a)
            np.testing.assert_allclose(info["position"], np.asarray(s.info["position"]),
                                       atol=1e-3)
            assert (term, trunc) == (bool(s.done), bool(s.truncated)), (ep, t)
            terms = {k: float(v) for k, v in s.metrics.items() if k.startswith("reward/")}
            for k, v in terms.items():
                assert info[k] == pytest.approx(v, abs=1e-4), (ep, t, k)
            assert reward == pytest.approx(float(s.reward), abs=1e-4)
            if term or trunc:
                outcomes.append(next(k for k in ("arrived", "collided", "out_of_range")
                                     if info[k]) if term else "timeout")
                assert info[outcomes[-1]] == (float(s.metrics[outcomes[-1]]) > 0) \
                    if term else True
                break
            # Readings / 30 m: Bullet's margin at edges allows ~1e-3.
            np.testing.assert_allclose(obs, np.asarray(s.obs), atol=2e-3)
    assert len(outcomes) == 6 and "collided" in outcomes


def test_scene_loading_and_errors(worlds, preset_scenes):
    urban = preset_scenes["urban"]
    env = worlds["urban"]
    n_box, n_cyl = int(urban.box_valid.sum()), int(urban.cyl_valid.sum())
    assert n_box < urban.num_boxes  # padding rows exist and are skipped
    assert env.num_bodies == 1 + n_box + n_cyl + 1  # ground, obstacles, UAV
    depth = PyBulletUAVEnv("urban", obs="depth", geometry=urban)
    obs, info = depth.reset(seed=0)
    assert obs.shape == (1 + 48 * 48 + 8,) == (depth.obs_size,)
    assert obs.dtype == np.float32 and info["depth"].shape == (48, 48)
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        depth.step(np.zeros(4))
    depth.close()
    with pytest.raises(ConfigError, match="point_mass"):
        PyBulletUAVEnv("urban", dynamics={"model": "quadrotor"}, geometry=urban)
    with pytest.raises(ConfigError, match="avoidance"):
        PyBulletUAVEnv("urban", avoidance={"source": "expert"}, geometry=urban)
