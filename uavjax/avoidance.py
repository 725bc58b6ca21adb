"""The avoidance state (SPEC §6, §9): the flag f, the secondary target, the expert rule.

* **Secondary target** (paper fig. 3): among the 7 horizontal range sensors reading more
  than ``beta_sec``, take the one closest in angle to the target bearing; the secondary
  target is the point ``sec_distance`` along it, at the target's height. It is chosen when
  the UAV enters the avoidance state and again whenever it comes within
  ``sec_reached_radius`` of it, so s_yaw measures how well the UAV steers towards it.
* **Flag sources**: none (always 0), the expert rule below (an upper bound for
  ablations), or any callable mapping the last ``history`` feature vectors ``[5, F]`` to
  P(avoidance) — the trained classifier of the -H models — thresholded at 0.5.
* **Leaving** (paper §3.3): once set, f stays 1 while an obstacle is within
  ``leave_range`` of a horizontal sensor, and returns to 0 when none is (``latch``).
* **Expert rule** (paper fig. 4): with the true scene, the UAV is avoiding when an
  obstacle blocks the straight horizontal path towards the target within
  ``expert_lookahead`` and is too tall to clear by a climb of ``expert_climb`` metres:
  a second ray, ``expert_climb`` higher, is blocked too. The default look-ahead, 25 m,
  is urban's ``beta_sec`` (SPEC §6: a reading beyond it is "free") and lies within the
  sensors' 30 m, so the rule judges only what the UAV can sense.
* **Classifier inputs**: the env keeps the last ``history`` feature vectors
  (``SimState.history``): the observation's features, then (``bearing_reading``, on by
  default, beyond SPEC §9) the range along the target's bearing divided by the sensor
  range — cast only where a classifier reads it or ``collect`` records it
  (``uavjax.env.build_env``'s ``classifier_inputs``). The 7 horizontal sensors are 30°
  apart and the target is often between them, so without that reading the classifier
  cannot tell whether the way to the target is blocked (``benchmarks/README.md``, "What
  the classifier reads"). The policy never sees it: the observation is SPEC §4's.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from uavjax.config import bounded
from uavjax.raycast import cast_rays
from uavjax.scenes import Scene
from uavjax.sensors import (
    HORIZONTAL,
    MIN_HORIZONTAL,
    horizontal_direction,
    sensor_directions,
)

AVOIDANCE_SOURCES = ("none", "expert", "classifier")


@dataclasses.dataclass(frozen=True)
class AvoidanceConfig:
    """Avoidance-state constants; ``source`` is set by ``make_env(avoidance=...)``."""

    source: str = bounded("none", choices=AVOIDANCE_SOURCES)
    beta_sec: float = bounded(25.0, 0.0, doc="free-sensor threshold β (m)")
    sec_distance: float = bounded(30.0, 0.0, lo_open=True,
                                  doc="secondary target distance along the sensor (m)")
    sec_reached_radius: float = bounded(5.0, 0.0, doc="re-select within this (m)")
    leave_range: float = bounded(30.0, 0.0, doc="f → 0 when no obstacle this close")
    latch: bool = bounded(True, doc="keep f until no obstacle is near (paper §3.3)")
    history: int = bounded(5, 1, 64, doc="feature vectors the classifier sees")
    threshold: float = bounded(0.5, 0.0, 1.0, doc="P(avoidance) threshold")
    expert_lookahead: float = bounded(25.0, 0.0, lo_open=True, doc="(m)")
    expert_climb: float = bounded(5.0, 0.0, doc="a climb this small clears it (m)")
    bearing_reading: bool = bounded(
        True, doc="the classifier's feature vectors end with the range along the "
        "target's bearing (uavjax.sensors.bearing_reading)")


def signed_angle_deg(heading: jax.Array, vec: jax.Array) -> jax.Array:
    """Horizontal angle from ``heading [3]`` to ``vec [3]`` in degrees, (−180, 180].

    Positive counter-clockwise (towards +y from +x); 0 when ``vec`` is horizontally zero.
    """
    cross = heading[0] * vec[1] - heading[1] * vec[0]
    dot = heading[0] * vec[0] + heading[1] * vec[1]
    return jnp.degrees(jnp.arctan2(cross, dot))


def select_secondary(position: jax.Array, heading: jax.Array, target: jax.Array,
                     horizontal: jax.Array, cfg: AvoidanceConfig
                     ) -> tuple[jax.Array, jax.Array]:
    """Secondary target from the horizontal readings ``horizontal [7]`` (m).

    Returns ``(point [3], exists [])``; ``exists`` is False when no sensor is free.
    """
    dirs = sensor_directions(heading)[HORIZONTAL]
    to_target = target - position
    angle = jnp.abs(jax.vmap(signed_angle_deg, (0, None))(dirs, to_target))
    free = horizontal > cfg.beta_sec
    best = jnp.argmin(jnp.where(free, angle, jnp.inf))
    point = position + cfg.sec_distance * dirs[best]
    point = point.at[2].set(target[2])
    return point, jnp.any(free)


def expert_says_avoid(scene: Scene, position: jax.Array, target: jax.Array,
                      cfg: AvoidanceConfig) -> jax.Array:
    """SPEC §9's rule with the true scene: blocked ahead, too tall for a small climb. ``[]``."""
    x_axis = jnp.array([1.0, 0.0, 0.0])  # any: the verdict is False straight above
    direction, dist = horizontal_direction(position, target, x_axis)
    look = jnp.minimum(cfg.expert_lookahead, dist)
    origins = jnp.stack([position, position + jnp.array([0.0, 0.0, cfg.expert_climb])])
    d = cast_rays(scene, origins, jnp.broadcast_to(direction, (2, 1, 3)),
                  cfg.expert_lookahead)[:, 0]
    return (d[0] < look) & (d[1] < look) & (dist > MIN_HORIZONTAL)


def update_flag(prev: jax.Array, says_avoid: jax.Array, horizontal: jax.Array,
                cfg: AvoidanceConfig) -> jax.Array:
    """The flag f ``[]`` (bool) after this step's source verdict ``says_avoid``."""
    if cfg.source == "none":
        return jnp.zeros((), bool)
    near = jnp.min(horizontal) < cfg.leave_range
    keep = prev & near if cfg.latch else jnp.zeros((), bool)
    return says_avoid | keep
