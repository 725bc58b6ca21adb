"""uavjax.evaluation: the paper's metrics by hand, and rollouts of scripted policies."""

import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.env import make_env
from uavjax.evaluation import OUTCOMES, rollout, summarize

TARGET_AHEAD = 20.0  # m along +x, at the start height


def test_summarize_hand_computed():
    m = summarize(
        outcome=np.array([0, 0, 1, 3]),
        steps=np.array([100, 50, 20, 600]),
        distance=np.array([200.0, 300.0, 150.0, 400.0]),
    )
    assert m["trials"] == 4
    assert m["sr"] == pytest.approx(0.5)
    # (Σ steps / Σ D) · D̄ over the successes: (150 / 500) · 250.
    assert m["weighted_ass"] == pytest.approx(75.0)
    assert m["mean_steps_success"] == pytest.approx(75.0)
    assert m["collision_rate"] == pytest.approx(0.25)
    assert m["out_of_range_rate"] == pytest.approx(0.0)
    assert m["timeout_rate"] == pytest.approx(0.25)
    assert m["mean_steps"] == pytest.approx(192.5)


def test_summarize_weights_by_distance():
    # Equal distances: weighted ASS is the plain mean of the successful steps.
    m = summarize(np.array([0, 0]), np.array([10, 30]), np.array([100.0, 100.0]))
    assert m["weighted_ass"] == pytest.approx(20.0)
    # Unequal: (30 + 10) / (100 + 300) · 200 = 20 too, but the failures do not count,
    # and a far target's steps weigh less than a near one's.
    m = summarize(
        np.array([0, 0, 1]), np.array([60, 10, 5]), np.array([100.0, 300.0, 1.0])
    )
    assert m["weighted_ass"] == pytest.approx(70 / 400 * 200)
    assert m["mean_steps_success"] == pytest.approx(35.0)


def test_summarize_no_success():
    m = summarize(np.array([1, 2, 3]), np.array([5, 7, 600]), np.array([1.0, 2.0, 3.0]))
    assert m["sr"] == 0.0
    assert m["weighted_ass"] is None and m["mean_steps_success"] is None
    assert m["collision_rate"] == m["out_of_range_rate"] == m["timeout_rate"]
    assert m["collision_rate"] == pytest.approx(1 / 3)


@pytest.fixture(scope="module")
def open_env(tmp_path_factory):
    """An empty arena (per-episode scenes, no buildings or trees) with the target
    forced to ``TARGET_AHEAD`` m along +x at the start height."""
    # A ``scene=`` keyword override would clash with make_env's first argument, so the
    # scene changes go in a config file.
    empty = tmp_path_factory.mktemp("scene") / "empty.yaml"
    empty.write_text("scene:\n  grid: {lots_per_side: 0}\n  trees: {count: 0}\n")
    env = make_env("urban", random_scene=True, config=empty, max_steps=30)

    def reset(key):
        s = env.reset(key)
        target = s.sim.dyn.qpos[:3] + jnp.array([TARGET_AHEAD, 0.0, 0.0])
        dist = jnp.asarray(TARGET_AHEAD, s.sim.init_distance.dtype)
        sim = s.sim.replace(target=target, init_distance=dist)
        return s.replace(
            sim=sim, info={**s.info, "target": target, "init_distance": dist}
        )

    return env._replace(reset=reset)


def _constant_policy(action):
    a = jnp.asarray(action, jnp.float32)
    return lambda params, obs: a


def test_rollout_scripted_arrival(open_env):
    env = open_env
    assert not bool(jnp.any(env.scene.box_valid)) and not bool(
        jnp.any(env.scene.cyl_valid)
    )
    trials = 3
    roll = rollout(env, _constant_policy([1.0, 0.0, 0.0]), None, trials=trials, seed=0)
    # Closed form, an ideally tracking servo: the command after step k is k m/s (accel_max
    # 1 m/s per step, below v_max 10), so x_k = 0.5 · (1 + … + k) = k (k + 1) / 4 m;
    # arrival once within arrival_radius of the target.
    dt, radius = env.config.dynamics.control_dt, env.config.arrival_radius
    x = np.cumsum(dt * np.arange(1, 31))
    expected = int(np.argmax(x >= TARGET_AHEAD - radius)) + 1
    assert expected == 6
    np.testing.assert_array_equal(roll["outcome"], [OUTCOMES.index("success")] * trials)
    assert np.all(np.abs(roll["steps"] - expected) <= 1), roll["steps"]
    np.testing.assert_allclose(roll["distance"], TARGET_AHEAD, rtol=1e-6)
    pos = roll["positions"]
    assert pos.shape == (env.config.max_steps + 1, trials, 3)
    n = int(roll["steps"][0])
    # Flew along +x at constant height, then froze where the episode ended.
    assert np.all(np.diff(pos[: n + 1, :, 0], axis=0) > 0)
    flown = pos[: n + 1, :, 1:]
    np.testing.assert_allclose(
        flown, np.broadcast_to(pos[:1, :, 1:], flown.shape), atol=1e-3
    )
    np.testing.assert_array_equal(pos[n:], np.broadcast_to(pos[n], pos[n:].shape))
    assert np.linalg.norm(pos[n, 0] - roll["target"][0]) < radius
    assert np.all(np.isfinite(roll["episode_return"]))


def test_rollout_dive_is_a_collision(open_env):
    env = open_env
    roll = rollout(env, _constant_policy([0.0, 0.0, -1.0]), None, trials=2, seed=1)
    np.testing.assert_array_equal(roll["outcome"], [OUTCOMES.index("collision")] * 2)
    # From 10 m at up to 3 m/s down: the sphere (radius 0.5 m) touches the ground after
    # 0.5 + 1 + 1.5 + 1.5 · (k − 3) ≥ 9.5 m, i.e. around step 8.
    assert np.all(np.abs(roll["steps"] - 8) <= 1), roll["steps"]
    n = int(roll["steps"][0])
    z = roll["positions"][:, 0, 2]
    assert np.all(np.diff(z[: n + 1]) < 0)
    assert z[n] < 1.0 and np.all(z[n:] == z[n])
    m = summarize(roll["outcome"], roll["steps"], roll["distance"])
    assert m["collision_rate"] == 1.0 and m["weighted_ass"] is None


def test_rollout_hover_times_out(open_env):
    env = open_env
    roll = rollout(env, _constant_policy([0.0, 0.0, 0.0]), None, trials=2, seed=2)
    np.testing.assert_array_equal(roll["outcome"], [OUTCOMES.index("timeout")] * 2)
    np.testing.assert_array_equal(roll["steps"], [env.config.max_steps] * 2)
    np.testing.assert_allclose(roll["positions"][-1], roll["positions"][0], atol=1e-3)
