import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.dynamics import make_dynamics
from uavjax.env import METRIC_NAMES, make_env
from uavjax.scenes import scene_from_arrays
from uavjax.wrappers import batch_env, reset_slots_for


@pytest.fixture(scope="module")
def env():
    return make_env("urban")


@pytest.fixture(scope="module")
def jitted(env):
    return jax.jit(env.reset), jax.jit(env.step)


@pytest.fixture(scope="module")
def open_env():
    """An env whose scene lives in the state, so a test can put its own scene there."""
    env = make_env("urban", random_scene=True, max_steps=5)
    return env, env.reset(jax.random.key(0)), jax.jit(env.step)


def wall_scene(env, wall_x=None):
    """A scene with nothing in it but (optionally) one wall across the x axis."""
    if wall_x is None:
        return scene_from_arrays(num_boxes=2)
    return scene_from_arrays([(wall_x, 0.0, 30.0)], [(0.1, 50.0, 30.0)], num_boxes=2)


def placed(env, state, pos, target, vel=(0.0, 0.0, 0.0), scene=None):
    """The state with the UAV at ``pos``, the target at ``target``."""
    dyn = make_dynamics(env.config.dynamics)
    d = dyn.init(jnp.asarray(pos, jnp.float32), jnp.asarray(vel, jnp.float32))
    sim = state.sim.replace(dyn=d, v_cmd=jnp.asarray(vel, jnp.float32),
                            target=jnp.asarray(target, jnp.float32),
                            init_distance=jnp.linalg.norm(jnp.asarray(target) -
                                                          jnp.asarray(pos)))
    if scene is not None:
        sim = sim.replace(scene=scene)
    return state.replace(sim=sim)


def test_observation_layout(env, jitted):
    reset, step = jitted
    s = reset(jax.random.key(0))
    assert env.obs_size == 20 and s.obs.shape == (20,)
    # Readings / range in [0, 1]; at the start, 10 m up: d1 = 10 / 30.
    assert float(s.obs[0]) == pytest.approx(10.0 / 30.0, abs=1e-4)
    np.testing.assert_allclose(s.obs[12:15], [1.0, 0.0, 0.0])  # heading +x
    np.testing.assert_allclose(s.obs[15:18], 0.0)  # at rest
    assert float(s.obs[18]) == pytest.approx(1.0)  # distance / initial distance
    target = np.asarray(s.sim.target)
    bearing = np.degrees(np.arctan2(target[1], target[0]))
    assert float(s.obs[19]) == pytest.approx(bearing / 180.0, abs=1e-4)
    s2 = step(s, jnp.array([1.0, 0.0, 0.0]))
    # Commanded +1 m/s along x: velocity / v_max ≈ 0.1.
    assert float(s2.obs[15]) == pytest.approx(0.1, abs=0.01)
    assert set(s2.metrics) == set(METRIC_NAMES)


def test_flag_appended_and_depth_mode():
    e = make_env("urban", avoidance="expert")
    s = jax.jit(e.reset)(jax.random.key(0))
    assert e.obs_size == 21 and s.obs.shape == (21,)
    assert float(s.obs[-1]) in (0.0, 1.0)
    d = make_env("urban", obs="depth", sensors={"depth_width": 8, "depth_height": 8})
    s = jax.jit(d.reset)(jax.random.key(0))
    assert d.obs_size == 1 + 64 + 8
    assert s.info["depth"].shape == (8, 8)
    assert float(s.info["depth"].min()) >= 0.0 and float(s.info["depth"].max()) <= 1.0
    enc = make_env("urban", obs="depth", encoder=lambda r: jnp.full((40,), r.mean()),
                   sensors={"depth_width": 8, "depth_height": 8}, avoidance="expert")
    assert enc.obs_size == 50
    assert jax.jit(enc.reset)(jax.random.key(0)).obs.shape == (50,)


def test_classifier_history_ends_with_the_bearing_reading(open_env):
    """With the classifier's inputs, SimState.history holds the observation's features,
    then the range towards the target / range: a box corner 12 m away along the bearing
    reads 12 / 30, whatever the heading; the observation stays SPEC §4's 20 values.
    A baseline's env (no classifier) keeps the observation's features only."""
    assert open_env[0].history_size == open_env[0].feature_size == 20
    env = make_env("urban", random_scene=True, max_steps=5, classifier_inputs=True)
    state, step = env.reset(jax.random.key(0)), jax.jit(env.step)
    assert env.history_size == env.feature_size + 1 == 21
    wall = 12.0 / np.sqrt(2.0)  # a box whose corner lies ≈ 12 m along the bearing
    scene = scene_from_arrays([(wall + 0.6 + 40.0, wall + 0.6 + 40.0, 30.0)],
                              [(40.0, 40.0, 30.0)], num_boxes=2)
    s = placed(env, state, (0.0, 0.0, 20.0), (100.0, 100.0, 20.0), vel=(0.0, -1.0, 0.0),
               scene=scene)
    nxt = step(s, jnp.zeros(3))  # -1 m/s along y, heading −y: the target is 135° left
    p = np.asarray(nxt.info["position"])
    to = np.asarray(nxt.sim.target) - p
    b = to[:2] / np.linalg.norm(to[:2])
    # The ray from p along b meets the box's faces x = wall + 0.6 and y = wall + 0.6.
    want = max((wall + 0.6 - p[0]) / b[0], (wall + 0.6 - p[1]) / b[1])
    h = np.asarray(nxt.sim.history)
    assert h.shape == (5, 21) and nxt.obs.shape == (20,)
    np.testing.assert_allclose(h[-1, :20], np.asarray(nxt.obs), atol=1e-6)
    assert h[-1, 20] == pytest.approx(want / 30.0, abs=1e-4)
    off = make_env("urban", avoidance={"bearing_reading": False}, classifier_inputs=True)
    assert off.history_size == off.feature_size == 20


def test_determinism_and_no_recompilation(jitted):
    reset, step = jitted
    acts = jax.random.uniform(jax.random.key(5), (10, 3), minval=-1, maxval=1)

    def run(seed):
        s = reset(jax.random.key(seed))
        out = []
        for a in acts:
            s = step(s, a)
            out.append(np.asarray(s.obs))
        return np.stack(out)

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))
    assert step._cache_size() == 1 and reset._cache_size() == 1


def test_batch_equals_loop(env, jitted):
    reset, step = jitted
    benv = batch_env(env, 3, auto_reset=False)
    bs = jax.jit(benv.reset)(jax.random.key(7))
    keys = jax.random.split(jax.random.key(7), 3)
    singles = [reset(k) for k in keys]
    acts = jax.random.uniform(jax.random.key(8), (4, 3, 3), minval=-1, maxval=1)
    bstep = jax.jit(benv.step)
    for a in acts:
        bs = bstep(bs, a)
        singles = [step(s, a[i]) for i, s in enumerate(singles)]
    for i, s in enumerate(singles):
        np.testing.assert_allclose(bs.obs[i], s.obs, rtol=1e-5, atol=1e-5)
        assert float(bs.reward[i]) == pytest.approx(float(s.reward), abs=1e-5)


def test_arrival_ends_episode_with_reward(open_env):
    env, s0, step = open_env
    s = placed(env, s0, (0, 0, 10), (14, 0, 10), scene=wall_scene(env))
    for _ in range(10):
        s = step(s, jnp.array([1.0, 0.0, 0.0]))
        if bool(s.done):
            break
    assert bool(s.done) and not bool(s.truncated)
    assert float(s.metrics["arrived"]) == 1.0
    assert float(s.metrics["reward/arrival"]) == 8.0


def test_collision_ends_episode(open_env):
    env, s0, step = open_env
    # At 10 m/s towards a 0.2 m wall 20 m ahead: it must not tunnel through.
    s = placed(env, s0, (0, 0, 10), (300, 0, 10), vel=(10, 0, 0),
               scene=wall_scene(env, wall_x=20.0))
    for _ in range(8):
        s = step(s, jnp.array([1.0, 0.0, 0.0]))
        assert float(s.info["position"][0]) < 21.0 or bool(s.done)
        if bool(s.done):
            break
    assert bool(s.done) and float(s.metrics["collided"]) == 1.0
    assert float(s.metrics["reward/collision"]) == -12.0


def test_out_of_range_and_timeout(open_env):
    env, s0, step = open_env
    s = placed(env, s0, (597, 0, 10), (300, 0, 10), vel=(10, 0, 0),
               scene=wall_scene(env))
    s = step(s, jnp.array([1.0, 0.0, 0.0]))
    assert bool(s.done) and float(s.metrics["out_of_range"]) == 1.0
    assert float(s.metrics["reward/out_of_range"]) == -12.0
    s = placed(env, s0, (0, 0, 10), (300, 0, 10), scene=wall_scene(env))
    for _ in range(5):
        assert not bool(s.truncated)
        s = step(s, jnp.zeros(3))
    assert bool(s.truncated) and not bool(s.done) and int(s.sim.steps) == 5


N_RESET = 8  # envs of the auto-reset tests


@pytest.fixture(scope="module")
def reset_env():
    """``(env, batched(slots) -> (reset, step) jitted, (step, reset) jitted)`` of the
    auto-reset tests: one env (4-step episodes), each program traced and compiled once.
    The batch reset (every env from its own key) is the same whatever the slots."""
    env = make_env("urban", max_steps=4)
    reset = jax.jit(batch_env(env, N_RESET).reset)
    steps = {}

    def batched_fns(slots=None):
        slots = reset_slots_for(N_RESET) if slots is None else slots
        if slots not in steps:
            steps[slots] = jax.jit(batch_env(env, N_RESET, reset_slots=slots).step)
        return reset, steps[slots]

    return env, batched_fns, (jax.jit(env.step), jax.jit(env.reset))


def test_auto_reset_draws_new_targets(reset_env):
    env, batched, _ = reset_env
    n, horizon = N_RESET, env.config.max_steps
    reset, step = batched()  # the default reset slots: reset_slots_for(8) = 1 a pass
    s = reset(jax.random.key(0))
    first = np.asarray(s.sim.target)
    for _ in range(horizon):
        s = step(s, jnp.zeros((n, 3)))
    assert bool(jnp.all(s.truncated))
    new = np.asarray(s.sim.target)
    assert np.all(np.linalg.norm(new - first, axis=-1) > 1.0)
    assert len({tuple(t) for t in new.round(3)}) == n
    assert np.all(np.asarray(s.sim.steps) == 0)
    np.testing.assert_allclose(np.asarray(s.info["position"]),
                               np.broadcast_to(np.asarray(env.scene.start), (n, 3)))
    # The final observation of the finished episode is kept for the replay buffer.
    assert not np.allclose(s.info["final_obs"], s.obs)


@pytest.mark.parametrize("slots", [1, 3, 8])
def test_auto_reset_matches_a_per_env_loop(slots, reset_env):
    """Gathered resets (any number of passes) equal resetting each finished env alone.
    Slots 1: one env a pass (the default for 8 envs); 3: passes that do not divide the
    finished count; 8: every env in one pass."""
    env, batched, (one_step, one_reset) = reset_env
    n = N_RESET
    reset, step = batched(slots)
    s = reset(jax.random.key(5))
    # Stagger the episodes so a different subset finishes on each step.
    s = s.replace(sim=s.sim.replace(steps=jnp.arange(n) % 4))
    actions = jax.random.uniform(jax.random.key(6), (6, n, 3), minval=-1, maxval=1)
    rows = [jax.tree.map(lambda x, i=i: x[i], s) for i in range(n)]
    rows = [r.replace(info={k: v for k, v in r.info.items() if k != "final_obs"})
            for r in rows]
    for a in actions:
        s = step(s, a)
        for i in range(n):
            r = one_step(rows[i], a[i])
            if bool(r.done | r.truncated):
                fresh = one_reset(r.sim.key)
                info = {**fresh.info, **{k: r.info[k] for k in
                                         ("episode_return", "steps", "init_distance")}}
                r = r.replace(sim=fresh.sim, obs=fresh.obs, info=info)
            rows[i] = r
        for i in range(n):
            np.testing.assert_allclose(np.asarray(s.obs[i]), np.asarray(rows[i].obs),
                                       rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(np.asarray(s.sim.target[i]),
                                       np.asarray(rows[i].sim.target), rtol=1e-6)
            assert int(s.sim.steps[i]) == int(rows[i].sim.steps)
            assert float(s.info["episode_return"][i]) == pytest.approx(
                float(rows[i].info["episode_return"]), rel=1e-5, abs=1e-5)


def test_reset_slots_out_of_range_is_an_error(env):
    with pytest.raises(ValueError, match="reset_slots must be in"):
        batch_env(env, 4, reset_slots=5)


def test_random_and_adversarial_actions_stay_finite():
    env = make_env("urban")
    benv = batch_env(env, 64)
    s = jax.jit(benv.reset)(jax.random.key(0))
    bad = jnp.array([[jnp.nan, 0, 0], [jnp.inf, -jnp.inf, 1e30], [1e9, -1e9, 0.5]])

    @jax.jit
    def run(s, key):
        def body(s, k):
            a = jax.random.uniform(k, (64, 3), minval=-1.5, maxval=1.5)
            a = a.at[:3].set(bad)
            s = benv.step(s, a)
            return s, (jnp.all(jnp.isfinite(s.obs)), jnp.all(jnp.isfinite(s.reward)),
                       jnp.sum(s.metrics["nonfinite_action"]))
        return jax.lax.scan(body, s, jax.random.split(key, 600))

    s, (obs_ok, rew_ok, nonfinite) = run(s, jax.random.key(1))
    assert bool(jnp.all(obs_ok)) and bool(jnp.all(rew_ok))
    assert int(nonfinite[0]) == 2  # rows 0 and 1 hold NaN / inf


@pytest.mark.parametrize("fields, key", [
    ({"rewards": {"kind": "nice"}}, "rewards.kind: 'nice' is not one of"),
    ({"bogus": 1}, "bogus: unknown key"),
    ({"max_steps": 0}, "max_steps: must be >= 1"),
    ({"sensors": {"range": "far"}}, "sensors.range: expected a number"),
    ({"dynamics": {"physics_dt": 0.3}}, "dynamics.physics_dt: control_dt=0.5 is not"),
    ({"avoidance": {"threshold": 2}}, "avoidance.threshold: must be <= 1.0"),
])
def test_bad_env_config_is_one_line_error(fields, key):
    from uavjax.config import ConfigError

    with pytest.raises(ConfigError) as e:
        make_env("urban", **fields)
    assert str(e.value).startswith(key) and "\n" not in str(e.value), str(e.value)


def test_obs_target_height_option():
    env = make_env("urban", obs_target_height=True)
    s = jax.jit(env.reset)(jax.random.key(3))
    assert env.obs_size == 21 and s.obs.shape == (21,)
    dz = float(s.sim.target[2] - s.info["position"][2])
    assert float(s.obs[20]) == pytest.approx(dz / 120.0, abs=1e-6)


def test_shared_broad_phase_equals_brute_force():
    """The one broad phase per step (sensors + collision) changes no reading or verdict."""
    fast = batch_env(make_env("urban", max_steps=40), 32)
    brute = batch_env(make_env("urban", max_steps=40, sensors={"broad_phase": False}), 32)

    def run(benv):
        @jax.jit
        def go(key):
            s = benv.reset(key)

            def body(s, k):
                a = jax.random.uniform(k, (32, 3), minval=-1, maxval=1)
                s = benv.step(s, a)
                return s, (s.obs, s.done, s.metrics["collided"],
                           s.metrics["broadphase_overflow"])
            return jax.lax.scan(body, s, jax.random.split(jax.random.key(8), 60))[1]
        return go(jax.random.key(7))

    obs_f, done_f, col_f, over_f = run(fast)
    obs_b, done_b, col_b, _ = run(brute)
    assert float(jnp.sum(over_f)) == 0.0
    assert float(jnp.sum(col_b)) > 0  # the comparison covers collisions
    np.testing.assert_array_equal(np.asarray(col_f), np.asarray(col_b))
    np.testing.assert_array_equal(np.asarray(done_f), np.asarray(done_b))
    np.testing.assert_allclose(np.asarray(obs_f), np.asarray(obs_b), atol=1e-5)
