"""Issue 24's avoidance designs: r_sec as progress, the yaw term kept in part, the
clear-path leave rule with hysteresis, the duration cap, the bearing reading in the
observation — against hand-computed rewards and flags on constructed cases, dense
sampling of the scene, and the default design bit for bit against the code before them
(``tests/data/golden_avoidance.npz``)."""

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.avoidance import (
    AvoidanceConfig,
    FlagState,
    expert_says_avoid,
    initial_flag_state,
    next_flag,
    path_clear,
)
from uavjax.config import ConfigError
from uavjax.env import env_config, make_env
from uavjax.env_stages import (
    Avoidance,
    Events,
    ObsLayout,
    local_scene,
    navigation,
    sense,
    step_rewards,
)
from uavjax.gym import observation_bounds
from uavjax.rewards import RewardConfig, step_reward
from uavjax.scenes import scene_from_arrays

DATA = Path(__file__).parent / "data"
YAW = -0.4 * 40 / 180  # eq. 3 at 40°
WANDER = -0.02 * 100 / 250  # eq. 4–5 at 250 m
HEIGHT = -0.1  # eq. 6 at Δz = 12 m


def _golden_module():
    spec = importlib.util.spec_from_file_location(
        "make_golden_avoidance", DATA / "make_golden_avoidance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MG = _golden_module()


@pytest.fixture(scope="module")
def expert_env():
    """The golden rollouts' env: urban, the expert flag, the default design."""
    return MG.make()


@pytest.fixture(scope="module")
def rollouts(expert_env):
    """The golden rollouts with today's code: ``{seed: {name: [steps, ...]}}``."""
    return {seed: MG.rollout(seed, expert_env) for seed in (1, 4)}


def _reward(cfg, **kw):
    base = dict(yaw_deg=40.0, distance=250.0, dz=12.0, s_yaw_deg=5.0,
                has_sec_target=True, avoiding=True, dist_before=255.0, arrived=False,
                collided=False, out_of_range=False)
    base.update(kw)
    return step_reward(**{k: jnp.asarray(v) for k, v in base.items()}, cfg=cfg)


# ------------------------------------------------------------------ rewards


def test_sec_progress_pays_the_distance_gained_over_the_scale():
    cfg = RewardConfig(sec_kind="progress", sec_progress_scale=20.0)
    total, terms = _reward(cfg, sec_dist_before=30.0, sec_dist_after=25.5)
    assert float(terms["sec"]) == pytest.approx(4.5 / 20.0)
    assert float(terms["yaw"]) == 0.0  # removed in the state, as the paper
    assert float(total) == pytest.approx(4.5 / 20 + WANDER + HEIGHT, rel=1e-6)
    _, terms = _reward(cfg, sec_dist_before=25.0, sec_dist_after=28.0)  # moving away
    assert float(terms["sec"]) == pytest.approx(-3.0 / 20.0)
    _, terms = _reward(cfg, sec_dist_before=30.0, sec_dist_after=20.0,
                       has_sec_target=False)
    assert float(terms["sec"]) == 0.0
    total, terms = _reward(cfg, sec_dist_before=30.0, sec_dist_after=20.0,
                           avoiding=False)  # normal state: eq. 7
    assert float(terms["sec"]) == 0.0
    assert float(total) == pytest.approx(YAW + WANDER + HEIGHT, rel=1e-6)
    with pytest.raises(ValueError, match="sec_dist_before"):
        _reward(cfg)


def test_smaller_mu_and_a_kept_share_of_the_yaw_penalty():
    cfg = RewardConfig(sec_mu1=0.01, sec_mu2=0.03, sec_yaw_factor=0.25)
    total, terms = _reward(cfg)  # |s_yaw| = 5° < ξ₁: μ₂
    assert float(terms["sec"]) == pytest.approx(0.03)
    assert float(terms["yaw"]) == pytest.approx(0.25 * YAW)
    assert float(total) == pytest.approx(0.03 + 0.25 * YAW + WANDER + HEIGHT, rel=1e-6)
    _, terms = _reward(cfg, s_yaw_deg=20.0)  # ξ₁ ≤ 20° < ξ₂: μ₁
    assert float(terms["sec"]) == pytest.approx(0.01)
    _, terms = _reward(cfg, avoiding=False)  # the whole penalty outside the state
    assert float(terms["yaw"]) == pytest.approx(YAW)
    _, terms = _reward(RewardConfig())  # the paper: +0.0, never −0.0
    assert float(terms["yaw"]) == 0.0 and not np.signbit(np.asarray(terms["yaw"]))


def test_step_rewards_measures_progress_horizontally_to_the_secondary_target():
    cfg = RewardConfig(sec_kind="progress", sec_progress_scale=10.0)
    p0, p1 = jnp.array([0.0, 0.0, 10.0]), jnp.array([4.0, 3.0, 11.0])
    target = jnp.array([200.0, 0.0, 10.0])
    avoid = Avoidance(flag=jnp.bool_(True), sec_target=jnp.array([30.0, 0.0, 25.0]),
                      sec_exists=jnp.bool_(True))
    heading = jnp.array([0.8, 0.6, 0.0])
    nav = navigation(p1, heading, jnp.zeros(3), target, jnp.float32(200.0),
                     jnp.ones(3), jnp.float32(120.0))
    ev = Events(*(jnp.bool_(False),) * 3)
    _, terms = step_rewards(p0, p1, heading, target, nav, avoid, ev, cfg)
    gained = 30.0 - np.hypot(26.0, 3.0)  # the 15 m height difference does not count
    assert float(terms["sec"]) == pytest.approx(gained / 10.0, rel=1e-5)


# ------------------------------------------------------------------ flags


def _run_flags(cfg, says, clear=None, horizontal=None):
    """The flag after each step of verdicts ``says`` (and clear-path verdicts)."""
    fs = initial_flag_state(cfg)
    out = []
    for i, s in enumerate(says):
        h = jnp.full(7, 30.0) if horizontal is None else horizontal[i]
        c = None if clear is None else jnp.bool_(clear[i])
        fs = next_flag(fs, jnp.bool_(s), h, c, cfg)
        out.append(int(fs.flag))
    return out


def test_clear_path_leaves_on_the_kth_consecutive_clear_step():
    cfg = AvoidanceConfig(source="expert", leave="clear_path", clear_steps=3)
    # Entered at step 0, blocked at 1, clear from 2: counts 1, 2, 3 → off at step 4.
    assert _run_flags(cfg, [1, 0, 0, 0, 0, 0], [0, 0, 1, 1, 1, 1]) == [1, 1, 1, 1, 0, 0]
    # A blocked step restarts the count.
    assert _run_flags(cfg, [1, 0, 0, 0, 0, 0, 0],
                      [0, 1, 1, 0, 1, 1, 1]) == [1, 1, 1, 1, 1, 1, 0]
    one = AvoidanceConfig(source="expert", leave="clear_path", clear_steps=1)
    assert _run_flags(one, [1, 0, 0], [1, 1, 1]) == [1, 0, 0]
    # Obstacles all round do not hold it (the latch would): only the path counts.
    near = jnp.full((4, 7), 5.0)
    assert _run_flags(one, [1, 0, 0, 0], [0, 1, 1, 1], near) == [1, 0, 0, 0]
    latch = AvoidanceConfig(source="expert")
    assert _run_flags(latch, [1, 0, 0, 0], None, near) == [1, 1, 1, 1]


def test_duration_cap_ends_the_state_until_the_verdict_drops():
    cfg = AvoidanceConfig(source="expert", max_steps=3)
    says = [1, 1, 1, 1, 1, 1, 0, 1, 1]
    assert _run_flags(cfg, says) == [1, 1, 1, 0, 0, 0, 0, 1, 1]
    near = jnp.full((5, 7), 5.0)  # the latch would hold f for ever
    two = AvoidanceConfig(source="expert", max_steps=2)
    assert _run_flags(two, [1, 0, 0, 0, 0], None, near) == [1, 1, 0, 0, 0]
    both = AvoidanceConfig(source="expert", leave="clear_path", clear_steps=2,
                           max_steps=4)
    assert _run_flags(both, [1] * 6, [0] * 6) == [1, 1, 1, 1, 0, 0]


def test_defaults_keep_no_counter(expert_env):
    fs = initial_flag_state(AvoidanceConfig(source="expert"))
    assert fs.clear_count is None and fs.duration is None
    s = jax.eval_shape(expert_env.reset, jax.random.key(0))
    assert s.sim.clear_count is None and s.sim.avoid_steps is None


def _inside(p, sc) -> np.ndarray:
    """``[N]`` whether points ``p [N, 3]`` lie in a box or cylinder of ``sc`` (NumPy)."""
    bc, bh = np.asarray(sc.box_center), np.asarray(sc.box_half)
    in_box = np.all(np.abs(p[:, None] - bc[None]) <= bh[None], -1) & np.asarray(
        sc.box_valid)[None]
    cc, cr = np.asarray(sc.cyl_center), np.asarray(sc.cyl_radius)
    horiz = np.linalg.norm(p[:, None, :2] - cc[None], axis=-1)
    in_cyl = ((horiz <= cr[None]) & (p[:, None, 2] <= np.asarray(sc.cyl_height)[None])
              & (p[:, None, 2] >= 0) & np.asarray(sc.cyl_valid)[None])
    return in_box.any(1) | in_cyl.any(1)


def _first_hit(sc, pos, target, reach, step=0.02) -> float:
    """Distance to the first point inside an obstacle along the horizontal bearing to
    ``target`` (dense sampling), or inf within ``reach``."""
    d = np.asarray(target, np.float64) - pos
    d[2] = 0.0
    d /= np.linalg.norm(d)
    t = np.arange(0.0, reach + step, step)
    hit = _inside(pos[None] + t[:, None] * d[None], sc)
    return float(t[np.argmax(hit)]) if hit.any() else np.inf


def test_path_clear_on_constructed_walls():
    cfg = AvoidanceConfig(source="expert", clear_lookahead=25.0)
    clear = jax.jit(lambda sc, p, t: path_clear(sc, p, t, cfg))  # one shape: one compile
    pos, target = jnp.array([0.0, 0.0, 10.0]), jnp.array([200.0, 0.0, 10.0])
    wall = lambda x: scene_from_arrays([(x, 0.0, 30.0)], [(1.0, 30.0, 30.0)])  # noqa: E731
    assert not bool(clear(wall(20.0), pos, target))  # 19 m ahead
    assert bool(clear(wall(40.0), pos, target))  # beyond the look-ahead
    assert bool(clear(wall(20.0), pos, jnp.array([10.0, 0, 10])))  # behind the target
    assert bool(clear(wall(20.0), pos, jnp.array([0.0, 200, 10])))  # aside
    low = scene_from_arrays([(20.0, 0.0, 4.0)], [(1.0, 30.0, 4.0)])  # under the UAV
    assert bool(clear(low, pos, target))
    tree = scene_from_arrays(cyl_center=[(15.0, 0.5)], cyl_radius=[1.0],
                             cyl_height=[20.0])
    assert not bool(clear(tree, pos, target))


def _random_scene(seed: int):
    """A 100 m square of random boxes and cylinders (NumPy draws)."""
    rng = np.random.default_rng(seed)
    n, m = 14, 10
    centre = np.c_[rng.uniform(-50, 50, (n, 2)), np.zeros(n)]
    half = rng.uniform([2, 2, 5], [8, 8, 30], (n, 3))
    centre[:, 2] = half[:, 2]
    return scene_from_arrays(centre, half, rng.uniform(-50, 50, (m, 2)),
                             rng.uniform(0.5, 3, m), rng.uniform(8, 40, m))


def test_path_clear_agrees_with_dense_sampling():
    sc, cfg = _random_scene(3), AvoidanceConfig(source="expert", clear_lookahead=25.0)
    rng = np.random.default_rng(11)
    pos = rng.uniform([-45, -45, 3], [45, 45, 35], (64, 3)).astype(np.float32)
    tgt = (pos + rng.normal(0, 40, (64, 3)) * [1, 1, 0]).astype(np.float32)
    got = np.asarray(jax.jit(jax.vmap(lambda p, t: path_clear(sc, p, t, cfg)))(pos, tgt))
    checked = blocked = 0
    for p, t, g in zip(pos, tgt, got, strict=True):
        if _inside(p[None], sc)[0]:
            continue  # inside a building: no ray question
        look = min(25.0, float(np.linalg.norm((t - p)[:2])))
        hit = _first_hit(sc, p, t, 25.0)
        if abs(hit - look) < 0.05:
            continue  # on the boundary within the sampling step
        assert bool(g) == (hit > look), (p, t, hit, look)
        checked += 1
        blocked += hit < look
    assert checked >= 30 and 3 <= blocked <= checked - 3  # both verdicts exercised


# ------------------------------------------------------------------ in the env


def test_default_design_unchanged_bit_for_bit(rollouts):
    golden = np.load(DATA / "golden_avoidance.npz")
    for seed, got in rollouts.items():
        for k in ("obs", "rew", "flag", "sec_target", *MG.TERMS):
            v, want = got[k], golden[f"s{seed}_{k}"]
            assert v.dtype == want.dtype and v.tobytes() == want.tobytes(), (seed, k)
    # explicit defaults are the same choice
    explicit = dict(rewards={"sec_kind": "paper", "sec_yaw_factor": 0.0},
                    avoidance={"leave": "latch", "max_steps": 0},
                    obs_bearing_reading=False)
    assert env_config("urban", explicit) == env_config("urban")


@pytest.mark.slow
def test_env_flag_follows_clear_path_and_cap_from_the_verdicts():
    av = {"leave": "clear_path", "clear_steps": 2, "max_steps": 12}
    env = make_env("urban", avoidance={"source": "expert", **av}, max_steps=200)
    cfg = env.config.avoidance
    step, s = jax.jit(env.step), jax.jit(env.reset)(jax.random.key(4))
    pos, tgt, flags = [s.info["position"]], [s.info["target"]], [bool(s.sim.flag)]
    for _ in range(70):
        s = step(s, MG.policy(s))
        assert not bool(s.done)  # one episode, so the replay below needs no reset
        pos.append(s.info["position"])
        tgt.append(s.info["target"])
        flags.append(bool(s.sim.flag))
    pos, tgt = jnp.stack(pos), jnp.stack(tgt)
    says = jax.jit(jax.vmap(lambda p, t: expert_says_avoid(env.scene, p, t, cfg)))(pos, tgt)
    clear = jax.jit(jax.vmap(lambda p, t: path_clear(env.scene, p, t, cfg)))(pos, tgt)
    # The rule in plain Python, from the verdicts on the whole scene.
    f, count, dur, want = False, 0, 0, []
    for sa, cl in zip(np.asarray(says), np.asarray(clear), strict=True):
        count = count + 1 if (f and cl) else 0
        held = bool(sa) or (f and count < 2)
        count = count if held else 0
        dur = dur + 1 if held else 0
        f = held and dur <= 12
        want.append(f)
    assert flags == want
    assert 0 < sum(want) < len(want) and any(np.diff(np.asarray(want, int)) < 0)


def test_bearing_reading_in_the_observation():
    # The sensing stage on a constructed scene: the 20 values as without the reading,
    # then the reading, against dense sampling of the scene.
    sc, sensors = _random_scene(5), env_config("urban").sensors
    rng = np.random.default_rng(2)
    pos = rng.uniform([-45, -45, 3], [45, 45, 35], (48, 3)).astype(np.float32)
    pos = pos[~_inside(pos, sc)]
    tgt = (pos + rng.normal(0, 40, (len(pos), 3))).astype(np.float32)
    v_max = jnp.array([10.0, 10.0, 3.0])

    def sensed(layout, p, t):
        local = local_scene(sc, p, sensors)
        return sense(sc, local, p, jnp.array([0.6, 0.8, 0.0]), jnp.ones(3), t,
                     jnp.float32(300.0), jax.random.key(0), sensors, v_max,
                     layout).features

    both = jax.jit(jax.vmap(lambda p, t: (sensed(ObsLayout(), p, t),
                                          sensed(ObsLayout(obs_bearing=True), p, t))))
    plain, with_reading = both(jnp.asarray(pos), jnp.asarray(tgt))
    assert with_reading.shape[1] == 21
    assert np.asarray(with_reading[:, :20]).tobytes() == np.asarray(plain).tobytes()
    want = []
    for p, t in zip(pos.astype(np.float64), tgt, strict=True):
        hit = min(_first_hit(sc, p, t, 30.0), 30.0)
        want.append(30.0 if hit >= np.linalg.norm((t - p)[:2]) else hit)
    np.testing.assert_allclose(np.asarray(with_reading[:, 20]) * 30.0, want, atol=0.03)
    assert 5 <= (np.asarray(want) < 30.0).sum() <= len(want) - 5  # both kinds


def test_bearing_reading_sizes_in_the_env_and_adapters():
    key = jax.random.key(2)
    env = make_env("urban", obs_bearing_reading=True, avoidance="expert")
    assert env.obs_size == 22 and env.feature_size == 21  # 20, the reading, the flag
    assert env.history_size == 21  # a classifier's vector has the reading once
    assert jax.eval_shape(env.reset, key).obs.shape == (22,)
    low, high = observation_bounds(env)
    assert low.shape == (22,) and (low[20], high[20]) == (0.0, 1.0)
    depth = make_env("urban", obs="depth", sensors={"depth_width": 8, "depth_height": 8},
                     obs_bearing_reading=True, avoidance="expert",
                     encoder=lambda r: jnp.tanh(r.reshape(-1)[:40]))
    assert depth.obs_size == 1 + 40 + 8 + 1 + 1
    shape = jax.eval_shape(depth.step, jax.eval_shape(depth.reset, key), jnp.zeros(3))
    assert shape.obs.shape == (depth.obs_size,)
    low, high = observation_bounds(depth)
    assert low.shape == (depth.obs_size,) and (low[-2], high[-2]) == (0.0, 1.0)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("over, key", [
    ({"avoidance": {"leave": "never"}}, "avoidance.leave"),
    ({"avoidance": {"max_steps": -1}}, "avoidance.max_steps"),
    ({"avoidance": {"clear_steps": 0}}, "avoidance.clear_steps"),
    ({"avoidance": {"clear_lookahead": 0.0}}, "avoidance.clear_lookahead"),
    ({"avoidance": {"source": "expert", "leave": "clear_path", "clear_lookahead": 40.0}},
     "avoidance.clear_lookahead"),
    ({"avoidance": {"leave": "clear_path", "latch": False}}, "avoidance.leave"),
    ({"rewards": {"sec_kind": "farm"}}, "rewards.sec_kind"),
    ({"rewards": {"sec_progress_scale": 0.0}}, "rewards.sec_progress_scale"),
    ({"rewards": {"sec_yaw_factor": 1.5}}, "rewards.sec_yaw_factor"),
    ({"obs_bearing_reading": "yes"}, "obs_bearing_reading"),
    ({"num_uavs": 2, "avoidance": {"max_steps": 5}}, "avoidance.leave / max_steps"),
])
def test_bad_values_are_one_line_errors(over, key):
    with pytest.raises(ConfigError) as e:
        env_config("urban", over)
    msg = str(e.value)
    assert key in msg and "\n" not in msg


def test_flag_state_is_a_pytree_under_jit():
    cfg = AvoidanceConfig(source="expert", leave="clear_path", max_steps=5)
    f = jax.jit(lambda fs, s, c: next_flag(fs, s, jnp.full(7, 30.0), c, cfg))
    fs = f(initial_flag_state(cfg), jnp.bool_(True), jnp.bool_(False))
    assert isinstance(fs, FlagState) and int(fs.duration) == 1 and int(fs.clear_count) == 0
