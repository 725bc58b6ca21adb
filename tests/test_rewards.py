"""Each reward term against values computed by hand from the paper's equations 3–9."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.rewards import (
    RewardConfig,
    height_penalty,
    progress_term,
    secondary_reward,
    step_reward,
    wander_penalty,
    yaw_penalty,
)

CFG = RewardConfig()


@pytest.mark.parametrize("yaw, want", [
    (0.0, 0.0), (14.9, 0.0), (-14.9, 0.0),
    (15.0, -0.4 * 15 / 180),        # at ψ the penalty starts: −ξ·|yaw|/180
    (-90.0, -0.4 * 90 / 180),        # = −0.2
    (180.0, -0.4),
])
def test_yaw_penalty_eq3(yaw, want):
    assert float(yaw_penalty(jnp.float32(yaw), CFG)) == pytest.approx(want, abs=1e-7)


@pytest.mark.parametrize("d, want", [
    (0.0, -0.02), (50.0, -0.02), (100.0, -0.02),   # d < λ is clipped to λ
    (200.0, -0.02 * 100 / 200), (1000.0, -0.002),
])
def test_wander_penalty_eq4_5(d, want):
    assert float(wander_penalty(jnp.float32(d), CFG)) == pytest.approx(want, rel=1e-6)


@pytest.mark.parametrize("dz, want", [
    (0.0, 0.0), (9.99, 0.0), (-9.99, 0.0), (10.0, -0.1), (-19.9, -0.1), (20.0, -0.2),
    (-75.0, -0.2),
])
def test_height_penalty_eq6(dz, want):
    assert float(height_penalty(jnp.float32(dz), CFG)) == pytest.approx(want)


@pytest.mark.parametrize("s_yaw, has, want", [
    (0.0, True, 0.15), (-9.9, True, 0.15), (10.0, True, 0.05), (29.9, True, 0.05),
    (30.0, True, 0.0), (-170.0, True, 0.0), (0.0, False, 0.0),
])
def test_secondary_reward_eq8(s_yaw, has, want):
    got = secondary_reward(jnp.float32(s_yaw), jnp.bool_(has), CFG)
    assert float(got) == pytest.approx(want)


def _step(**kw):
    base = dict(yaw_deg=40.0, distance=250.0, dz=12.0, s_yaw_deg=5.0,
                has_sec_target=True, avoiding=False, dist_before=255.0, arrived=False,
                collided=False, out_of_range=False)
    base.update(kw)
    cfg = base.pop("cfg", CFG)
    return step_reward(**{k: jnp.asarray(v) for k, v in base.items()}, cfg=cfg)


def test_normal_state_is_eq7():
    total, terms = _step()
    want = -0.4 * 40 / 180 + (-0.02 * 100 / 250) + (-0.1)
    assert float(total) == pytest.approx(want, rel=1e-6)
    assert float(terms["sec"]) == 0.0 and float(terms["progress"]) == 0.0


def test_avoidance_state_is_eq9():
    total, terms = _step(avoiding=True)
    want = 0.15 + (-0.02 * 100 / 250) + (-0.1)  # r_sec + r_wand + r_z, no yaw penalty
    assert float(total) == pytest.approx(want, rel=1e-6)
    assert float(terms["yaw"]) == 0.0


def test_sparse_terms():
    total, terms = _step(arrived=True, yaw_deg=0.0, dz=0.0, distance=5.0)
    assert float(terms["arrival"]) == 8.0
    assert float(total) == pytest.approx(8.0 - 0.02)
    _, terms = _step(collided=True, arrived=True)
    assert float(terms["collision"]) == -12.0 and float(terms["arrival"]) == 0.0
    _, terms = _step(out_of_range=True)
    assert float(terms["out_of_range"]) == -12.0
    # A collision that also leaves the arena is penalised once.
    total, terms = _step(out_of_range=True, collided=True, yaw_deg=0, dz=0)
    assert float(terms["out_of_range"]) == 0.0
    assert float(total) == pytest.approx(-12.0 - 0.008)


def test_progress_shaping_is_potential_based():
    cfg = RewardConfig(kind="progress", progress_scale=10.0, progress_gamma=0.98)
    # F = γΦ(s') − Φ(s), Φ = −d/10: from 255 m to 250 m.
    want = 0.98 * (-25.0) - (-25.5)
    assert float(progress_term(jnp.float32(255), jnp.float32(250), cfg)) == \
        pytest.approx(want, rel=1e-6)
    # Telescoping: over a path the discounted sum equals γ^T Φ(s_T) − Φ(s_0).
    d = np.array([300.0, 280.0, 290.0, 240.0, 200.0])
    f = [float(progress_term(jnp.float32(a), jnp.float32(b), cfg))
         for a, b in zip(d[:-1], d[1:], strict=True)]
    disc = sum(0.98**t * x for t, x in enumerate(f))
    assert disc == pytest.approx(0.98**4 * (-d[-1] / 10) - (-d[0] / 10), rel=1e-5)
    assert float(progress_term(jnp.float32(255), jnp.float32(250), CFG)) == 0.0


def test_jit_and_vmap():
    f = jax.jit(jax.vmap(lambda y: yaw_penalty(y, CFG)))
    np.testing.assert_allclose(f(jnp.array([0.0, 90.0])), [0.0, -0.2], rtol=1e-6)
