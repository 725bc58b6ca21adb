"""uavjax.evaluation: the paper's metrics by hand, and rollouts of scripted policies."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import binomtest, ttest_1samp, ttest_rel

from uavjax.env import make_env
from uavjax.evaluation import (
    OUTCOMES,
    compare_rows,
    evaluation_set_distance,
    make_rollout,
    model_row,
    outcome_codes,
    rollout,
    summarize,
    summarize_records,
    weighted_ass,
)

TARGET_AHEAD = 20.0  # m along +x, at the start height


def test_summarize_hand_computed():
    m = summarize(
        outcome=np.array([0, 0, 1, 3]),
        steps=np.array([100, 50, 20, 600]),
        distance=np.array([200.0, 300.0, 150.0, 400.0]),
    )
    assert m["trials"] == 4 and m["successes"] == 2
    assert m["sr"] == pytest.approx(0.5)
    # (Σ_ok steps / Σ_ok D) · D̄_all: (150 / 500) · (1050 / 4) = 78.75.
    assert m["mean_distance"] == pytest.approx(262.5)
    assert m["weighted_ass"] == pytest.approx(78.75)
    assert m["mean_steps_success"] == pytest.approx(75.0)
    assert m["collision_rate"] == pytest.approx(0.25)
    assert m["out_of_range_rate"] == pytest.approx(0.0)
    assert m["timeout_rate"] == pytest.approx(0.25)
    assert m["mean_steps"] == pytest.approx(192.5)
    # Wilson, 2 of 4, by scipy's own implementation.
    ref = binomtest(2, 4).proportion_ci(confidence_level=0.95, method="wilson")
    assert (m["sr_low"], m["sr_high"]) == pytest.approx((ref.low, ref.high))


def test_weighted_ass_differs_from_the_mean_steps():
    # All trials succeed: D̄_all is the successes' mean distance, and weighted ASS
    # is their mean step count whatever the distances.
    m = summarize(np.array([0, 0]), np.array([60, 10]), np.array([100.0, 300.0]))
    assert m["weighted_ass"] == pytest.approx(35.0) == m["mean_steps_success"]
    # One far trial fails: 20 steps over the 100 m trip, scaled to the set's mean
    # trip of 300 m, is 60 steps; the plain mean of the successes says 20.
    m = summarize(np.array([0, 1]), np.array([20, 5]), np.array([100.0, 500.0]))
    assert m["weighted_ass"] == pytest.approx(20 / 100 * 300)
    assert m["mean_steps_success"] == pytest.approx(20.0)
    # The formula SPEC §10 had (D̄ over the successes) is the plain mean: the bug.
    ok = np.array([True, False])
    old = 20 / 100 * np.array([100.0, 500.0])[ok].mean()
    assert old == pytest.approx(m["mean_steps_success"]) != m["weighted_ass"]
    # D̄_all can be given (the evaluation set's, when the arrays hold a subset).
    assert weighted_ass(np.array([0]), np.array([20]), np.array([100.0]),
                        mean_distance=250.0) == pytest.approx(50.0)
    assert weighted_ass(np.array([1, 2]), np.array([3, 4]), np.ones(2)) is None


def test_short_trips_only_do_not_look_efficient():
    distance = np.array([100.0, 100.0, 500.0, 500.0])  # one fixed evaluation set
    # A reaches only the two short targets, 20 steps each (0.2 steps / m).
    short = summarize(np.array([0, 0, 1, 1]), np.array([20, 20, 9, 9]), distance)
    # B reaches all four at 0.15 steps / m.
    every = summarize(np.array([0, 0, 0, 0]), np.array([15, 15, 75, 75]), distance)
    # The plain mean of the successes ranks A first (20 against 45 steps)...
    assert short["mean_steps_success"] == pytest.approx(20.0)
    assert every["mean_steps_success"] == pytest.approx(45.0)
    # ...weighted ASS ranks B first: 0.2 · 300 = 60 against 0.15 · 300 = 45.
    assert short["weighted_ass"] == pytest.approx(60.0)
    assert every["weighted_ass"] == pytest.approx(45.0)
    assert short["weighted_ass"] > short["mean_steps_success"]


def test_outcome_names_and_bad_codes():
    by_name = summarize(np.array(["success", "collision", "timeout"]),
                        np.array([5, 6, 7]), np.array([10.0, 20.0, 30.0]))
    by_code = summarize(np.array([0, 1, 3]), np.array([5, 6, 7]),
                        np.array([10.0, 20.0, 30.0]))
    assert by_name == by_code
    with pytest.raises(ValueError, match="outcome"):
        outcome_codes(np.array(["crashed"]))
    with pytest.raises(ValueError, match="outcome"):
        outcome_codes(np.array([0, 4]))


def _records(rng, sr, steps_per_m, distance):
    ok = rng.random(distance.size) < sr
    steps = np.where(ok, steps_per_m * distance, 600).astype(int)
    return {"outcome": np.where(ok, 0, 1), "steps": steps, "distance": distance}


def test_model_row_and_comparison_against_scipy():
    rng = np.random.default_rng(0)
    distance = rng.uniform(150.0, 550.0, 40)
    seeds = range(6)
    a = {s: summarize_records(_records(rng, 0.9, 0.5, distance)) for s in seeds}
    b = {s: summarize_records(_records(rng, 0.6, 0.6, distance)) for s in seeds}
    ra, rb = model_row(a), model_row(b)
    assert ra["seeds"] == [str(s) for s in seeds]
    srs = np.array([a[s]["successes"] / 40 for s in seeds])
    ref = ttest_1samp(srs, 0.0).confidence_interval(0.95)
    assert ra["sr"]["mean"] == pytest.approx(srs.mean())
    assert ra["sr"]["sd"] == pytest.approx(np.sqrt(np.sum((srs - srs.mean()) ** 2) / 5))
    assert (ra["sr"]["low"], ra["sr"]["high"]) == pytest.approx((ref.low, ref.high))
    w = binomtest(a[3]["successes"], 40).proportion_ci(method="wilson")
    assert ra["per_seed"]["3"]["sr_low"] == pytest.approx(w.low)
    assert ra["per_seed"]["3"]["sr_high"] == pytest.approx(w.high)
    # Paired by seed: the t interval of the differences.
    c = compare_rows(ra, rb, "sr")
    srb = np.array([b[s]["successes"] / 40 for s in seeds])
    ref = ttest_rel(srs, srb).confidence_interval(0.95)
    assert c.paired and (c.difference.low, c.difference.high) == pytest.approx(
        (ref.low, ref.high))
    assert c.verdict == "better" and c.claim == "better"  # 0.9 against 0.6
    # Weighted ASS: lower is better; a is the more efficient per metre.
    assert compare_rows(ra, rb, "weighted_ass").verdict == "better"
    # Different seed sets: unpaired (Welch); three seeds are too few for a claim.
    rc = model_row({s: a[s] for s in range(3)})
    c = compare_rows(rc, rb, "sr")
    assert not c.paired and c.claim.startswith("no claim")


def test_evaluation_set_distance():
    d = np.array([100.0, 200.0, 600.0])
    assert evaluation_set_distance([{"distance": d}, {"distance": d.copy()}]) == 300.0
    with pytest.raises(ValueError, match="same evaluation set"):
        evaluation_set_distance([{"distance": d}, {"distance": d[::-1]}])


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


def scripted_act(dive_aside, obs):
    """Ahead → fly +x; behind → dive; to the side → hover, or dive where ``dive_aside``
    > 0 (a parameter, not a second policy: both flights share one compiled rollout)."""
    yaw = jnp.abs(obs[-1])
    ahead, behind = yaw < 0.25, yaw > 0.75
    dive = jnp.array([0.0, 0.0, -1.0])
    aside = jnp.where(dive_aside > 0, dive, jnp.zeros(3))
    return jnp.where(ahead, jnp.array([1.0, 0.0, 0.0]), jnp.where(behind, dive, aside))


HOVER_ASIDE, DIVE_ASIDE = jnp.float32(0.0), jnp.float32(1.0)


@pytest.fixture(scope="module")
def scripted_run(tmp_path_factory):
    """``(env, run)``: the scripted env in an empty arena (per-episode scenes, no
    buildings or trees), each target ``TARGET_AHEAD`` m from the start at its height,
    and its rollout of :func:`scripted_act`, compiled once."""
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

    env = base._replace(reset=reset)
    return env, make_rollout(env, scripted_act, TRIALS)


@pytest.fixture(scope="module")
def scripted(scripted_run):
    """``(env, rollout arrays, kind [TRIALS])``: the scripted flights, hovering aside."""
    env, run = scripted_run
    roll = rollout(env, scripted_act, HOVER_ASIDE, trials=TRIALS, seed=0, run=run)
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


def test_rollout_that_ends_early_matches_stepping_every_step(scripted_run):
    """All trials end long before the time-out (fly ahead, else dive), so the rollout
    stops early; a plain loop over the batch env's steps for the full ``max_steps``,
    with the outcome codes and the frozen positions kept in NumPy, gives the same."""
    from uavjax.wrappers import batch_env

    env, run = scripted_run

    def act(params, obs):  # this flight's policy: ahead → +x, else dive
        ahead = jnp.abs(obs[-1]) < 0.25
        return jnp.where(ahead, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 0.0, -1.0]))

    # The same actions as scripted_act diving aside, through the compiled rollout.
    roll = rollout(env, scripted_act, DIVE_ASIDE, trials=TRIALS, seed=1, run=run)
    horizon = env.config.max_steps
    assert roll["steps"].max() < horizon // 2  # the early exit is exercised

    benv = batch_env(env, TRIALS, auto_reset=False)
    step, policy = jax.jit(benv.step), jax.jit(jax.vmap(act, (None, 0)))
    s = benv.reset(jax.random.key(1))
    alive = np.ones(TRIALS, bool)
    outcome, n = np.full(TRIALS, 3), np.zeros(TRIALS, int)
    pos = [np.asarray(s.info["position"])]
    for _ in range(horizon):
        s = step(s, policy(None, s.obs))
        m = {k: np.asarray(v) > 0 for k, v in s.metrics.items()
             if k in ("arrived", "collided", "out_of_range")}
        trunc = np.asarray(s.truncated)
        code = np.where(m["arrived"], 0, np.where(m["collided"], 1, np.where(
            m["out_of_range"], 2, 3)))
        ends = alive & (np.asarray(s.done) | trunc)
        outcome[ends] = code[ends]
        n += alive
        pos.append(np.where(alive[:, None], np.asarray(s.info["position"]), pos[-1]))
        alive &= ~ends
    assert not alive.any()
    assert set(outcome.tolist()) == {OUTCOMES.index("success"), OUTCOMES.index("collision")}
    np.testing.assert_array_equal(roll["outcome"], outcome)
    np.testing.assert_array_equal(roll["steps"], n)
    assert roll["positions"].shape == (horizon + 1, TRIALS, 3)
    np.testing.assert_allclose(roll["positions"], np.stack(pos), atol=1e-5)
