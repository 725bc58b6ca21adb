import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.avoidance import (
    AvoidanceConfig,
    expert_says_avoid,
    select_secondary,
    signed_angle_deg,
    update_flag,
)
from uavjax.scenes import scene_from_arrays

CFG = AvoidanceConfig(source="expert")


def scene_with_box(center, half):
    return scene_from_arrays([center], [half])


@pytest.mark.parametrize("vec, want", [
    ((1, 0, 0), 0.0), ((0, 1, 0), 90.0), ((0, -1, 0), -90.0), ((1, 1, 5), 45.0),
    ((-1, 0, 0), 180.0),
])
def test_signed_angle(vec, want):
    got = float(signed_angle_deg(jnp.array([1.0, 0, 0]), jnp.asarray(vec, jnp.float32)))
    assert got == pytest.approx(want, abs=1e-4)


def test_secondary_target_picks_free_sensor_closest_to_bearing():
    pos = jnp.array([0.0, 0.0, 10.0])
    heading = jnp.array([1.0, 0.0, 0.0])
    target = jnp.array([100.0, 100.0, 25.0])  # bearing +45°
    # Horizontal sensors at yaw −90, −60, −30, 0, 30, 60, 90: 30° and 60° are blocked.
    readings = jnp.array([30.0, 30.0, 30.0, 30.0, 5.0, 8.0, 30.0])
    point, ok = select_secondary(pos, heading, target, readings, CFG)
    assert bool(ok)
    # Free: −90, −60, −30, 0, 90 → closest to 45° is 0° (45° away) vs 90° (45° away):
    # ties resolve to the first, the 0° sensor.
    np.testing.assert_allclose(point, [30.0, 0.0, 25.0], atol=1e-4)
    readings = jnp.array([30.0, 30.0, 30.0, 5.0, 5.0, 8.0, 30.0])
    point, ok = select_secondary(pos, heading, target, readings, CFG)
    np.testing.assert_allclose(point, [0.0, 30.0, 25.0], atol=1e-4)  # the +90° sensor
    _, ok = select_secondary(pos, heading, target, jnp.full(7, 3.0), CFG)
    assert not bool(ok)


@pytest.mark.parametrize("height, want", [(60.0, True), (12.0, False)])
def test_expert_rule_tall_blocks_low_can_be_climbed(height, want):
    # A wall 20 m ahead across the path; UAV at 10 m. A 12 m wall is cleared by a 5 m
    # climb (the second ray at 15 m passes), a 60 m one is not.
    s = scene_with_box((20.0, 0.0, height / 2), (1.0, 30.0, height / 2))
    pos = jnp.array([0.0, 0.0, 10.0])
    target = jnp.array([200.0, 0.0, 10.0])
    assert bool(expert_says_avoid(s, pos, target, CFG)) == want


def test_expert_rule_ignores_obstacles_beyond_lookahead_or_target():
    s = scene_with_box((60.0, 0.0, 30.0), (1.0, 30.0, 30.0))
    pos = jnp.array([0.0, 0.0, 10.0])
    assert not bool(expert_says_avoid(s, pos, jnp.array([200.0, 0, 10]), CFG))  # 59 m
    s = scene_with_box((20.0, 0.0, 30.0), (1.0, 30.0, 30.0))
    assert not bool(expert_says_avoid(s, pos, jnp.array([10.0, 0, 10]), CFG))  # behind
    assert not bool(expert_says_avoid(s, pos, jnp.array([0.0, 200, 10]), CFG))  # aside


def test_flag_latches_until_no_obstacle_is_near():
    near = jnp.array([30.0, 30.0, 12.0, 30.0, 30.0, 30.0, 30.0])
    clear = jnp.full(7, 30.0)
    f = update_flag(jnp.bool_(False), jnp.bool_(True), near, CFG)
    assert bool(f)
    assert bool(update_flag(f, jnp.bool_(False), near, CFG))  # still near: stays set
    assert not bool(update_flag(f, jnp.bool_(False), clear, CFG))  # leaves
    none = AvoidanceConfig(source="none")
    assert not bool(update_flag(jnp.bool_(True), jnp.bool_(True), near, none))
    unlatched = AvoidanceConfig(source="expert", latch=False)
    assert not bool(update_flag(f, jnp.bool_(False), near, unlatched))
