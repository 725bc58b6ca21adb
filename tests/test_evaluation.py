"""uavjax.evaluation: the paper's metrics by hand, and rollouts of scripted policies."""

import jax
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


# Three kinds of trial, told apart by where the target is (the policy sees the bearing
# in the observation): ahead → fly +x and arrive; behind → dive into the ground; to the
# side → hover until the time-out. One rollout (one compile) flies all of them.
AHEAD, BEHIND, SIDE = 0, 1, 2
OFFSETS = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]) * TARGET_AHEAD
TRIALS = 12


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    """``(env, rollout arrays, kind [TRIALS])`` in an empty arena (per-episode scenes,
    no buildings or trees), each target ``TARGET_AHEAD`` m from the start at its height.
    """
    # A ``scene=`` keyword override would clash with make_env's first argument, so the
    # scene changes go in a config file.
    empty = tmp_path_factory.mktemp("scene") / "empty.yaml"
    empty.write_text("scene:\n  grid: {lots_per_side: 0}\n  trees: {count: 0}\n")
    base = make_env("urban", random_scene=True, config=empty, max_steps=30)
    # Sensors mode without the flag: obs[-1] is the signed yaw error / 180°.
    assert base.obs_size == 20

    def reset(key):
        s = base.reset(key)
        kind = jax.random.randint(jax.random.fold_in(key, 7), (), 0, 3)
        target = s.sim.dyn.qpos[:3] + jnp.asarray(OFFSETS, s.sim.target.dtype)[kind]
        dist = jnp.asarray(TARGET_AHEAD, s.sim.init_distance.dtype)
        sim = s.sim.replace(target=target, init_distance=dist)
        # Recompute the observation's yaw error for the moved target (heading is +x).
        to = target - s.sim.dyn.qpos[:3]
        yaw = jnp.degrees(jnp.arctan2(to[1], to[0])) / 180.0
        obs = s.obs.at[-1].set(yaw)
        info = {**s.info, "target": target, "init_distance": dist}
        return s.replace(sim=sim, obs=obs, info=info)

    def act(params, obs):
        yaw = jnp.abs(obs[-1])
        ahead, behind = yaw < 0.25, yaw > 0.75
        return jnp.where(
            ahead,
            jnp.array([1.0, 0.0, 0.0]),
            jnp.where(behind, jnp.array([0.0, 0.0, -1.0]), jnp.zeros(3)),
        )

    env = base._replace(reset=reset)
    roll = rollout(env, act, None, trials=TRIALS, seed=0)
    offset = roll["target"] - roll["positions"][0]
    kind = np.argmin(np.linalg.norm(offset[:, None] - OFFSETS[None], axis=-1), axis=1)
    assert set(kind.tolist()) == {AHEAD, BEHIND, SIDE}  # the seed draws every kind
    return env, roll, kind


def test_rollout_empty_scene_shapes(scripted):
    env, roll, _ = scripted
    assert not bool(jnp.any(env.scene.box_valid))
    assert not bool(jnp.any(env.scene.cyl_valid))
    assert roll["positions"].shape == (env.config.max_steps + 1, TRIALS, 3)
    assert roll["outcome"].shape == roll["steps"].shape == (TRIALS,)
    np.testing.assert_allclose(roll["distance"], TARGET_AHEAD, rtol=1e-6)
    assert np.all(np.isfinite(roll["episode_return"]))


def test_rollout_scripted_arrival(scripted):
    env, roll, kind = scripted
    ok = kind == AHEAD
    # Closed form, an ideally tracking servo: the command after step k is k m/s (accel_max
    # 1 m/s per step, below v_max 10), so x_k = 0.5 · (1 + … + k) = k (k + 1) / 4 m;
    # arrival once within arrival_radius of the target.
    dt, radius = env.config.dynamics.control_dt, env.config.arrival_radius
    x = np.cumsum(dt * np.arange(1, 31))
    expected = int(np.argmax(x >= TARGET_AHEAD - radius)) + 1
    assert expected == 6
    assert np.all(roll["outcome"][ok] == OUTCOMES.index("success"))
    assert np.all(np.abs(roll["steps"][ok] - expected) <= 1), roll["steps"][ok]
    pos = roll["positions"][:, ok]
    n = int(roll["steps"][ok][0])
    # Flew along +x at constant height, then froze where the episode ended.
    assert np.all(np.diff(pos[: n + 1, :, 0], axis=0) > 0)
    flown = pos[: n + 1, :, 1:]
    np.testing.assert_allclose(
        flown, np.broadcast_to(pos[:1, :, 1:], flown.shape), atol=1e-3
    )
    np.testing.assert_array_equal(pos[n:], np.broadcast_to(pos[n], pos[n:].shape))
    assert np.linalg.norm(pos[n, 0] - roll["target"][ok][0]) < radius


def test_rollout_dive_is_a_collision(scripted):
    _, roll, kind = scripted
    dive = kind == BEHIND
    assert np.all(roll["outcome"][dive] == OUTCOMES.index("collision"))
    # From 10 m at up to 3 m/s down: the sphere (radius 0.5 m) touches the ground after
    # 0.5 + 1 + 1.5 + 1.5 · (k − 3) ≥ 9.5 m, i.e. around step 8.
    assert np.all(np.abs(roll["steps"][dive] - 8) <= 1), roll["steps"][dive]
    n = int(roll["steps"][dive][0])
    z = roll["positions"][:, dive][:, 0, 2]
    assert np.all(np.diff(z[: n + 1]) < 0)
    assert z[n] < 1.0 and np.all(z[n:] == z[n])


def test_rollout_hover_times_out(scripted):
    env, roll, kind = scripted
    side = kind == SIDE
    assert np.all(roll["outcome"][side] == OUTCOMES.index("timeout"))
    assert np.all(roll["steps"][side] == env.config.max_steps)
    pos = roll["positions"][:, side]
    np.testing.assert_allclose(pos[-1], pos[0], atol=1e-3)


def test_rollout_summary(scripted):
    _, roll, kind = scripted
    m = summarize(roll["outcome"], roll["steps"], roll["distance"])
    assert m["sr"] == pytest.approx(np.mean(kind == AHEAD))
    assert m["collision_rate"] == pytest.approx(np.mean(kind == BEHIND))
    assert m["timeout_rate"] == pytest.approx(np.mean(kind == SIDE))
    assert m["out_of_range_rate"] == 0.0
    # All successes fly the same distance: weighted ASS is their mean step count.
    assert m["weighted_ass"] == pytest.approx(np.mean(roll["steps"][kind == AHEAD]))
