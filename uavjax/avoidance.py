"""The avoidance state (SPEC §6, §9): the flag f, the secondary target, the expert rule.

* **Secondary target** (paper fig. 3): among the 7 horizontal range sensors reading more
  than ``beta_sec``, take the one closest in angle to the target bearing; the secondary
  target is the point ``sec_distance`` along it, at the target's height. It is chosen when
  the UAV enters the avoidance state and again whenever it comes within
  ``sec_reached_radius`` of it, so s_yaw measures how well the UAV steers towards it.
* **Flag sources**: none (always 0), the expert rule below (an upper bound for
  ablations), or any callable mapping the last ``history`` feature vectors ``[5, F]`` to
  P(avoidance) — the trained classifier of the -H models — thresholded at 0.5.
* **Leaving** (paper §3.3), ``leave``: once set, f stays 1 while an obstacle is within
  ``leave_range`` of a horizontal sensor, and returns to 0 when none is (``latch``, the
  default); or f stays 1 until the straight horizontal path to the target is clear within
  ``clear_lookahead`` on ``clear_steps`` consecutive steps (``clear_path``: f is 0 from
  the k-th clear step on). ``latch: false`` holds nothing: f is the verdict of the step.
  ``max_steps`` (0: no limit) caps the avoidance state at that many consecutive steps;
  after the cap f stays 0 until the source's verdict has been "normal" for a step, so a
  source that keeps saying "avoid" cannot hold it. Issue 24: the latch keeps f on for
  about half of urban's steps, and r_sec can then be farmed (SPEC §6).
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
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavjax.config import ConfigError, bounded
from uavjax.raycast import cast_rays
from uavjax.scenes import Scene
from uavjax.sensors import (
    HORIZONTAL,
    MIN_HORIZONTAL,
    horizontal_direction,
    sensor_directions,
)

AVOIDANCE_SOURCES = ("none", "expert", "classifier")
#: How the avoidance state ends (``AvoidanceConfig.leave``).
LEAVE_RULES = ("latch", "clear_path")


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
    leave: str = bounded("latch", choices=LEAVE_RULES,
                         doc="latch (no obstacle near) | clear_path (way to the target "
                         "clear on clear_steps consecutive steps)")
    clear_lookahead: float = bounded(25.0, 0.0, lo_open=True,
                                     doc="clear_path: no obstacle this far ahead (m)")
    clear_steps: int = bounded(3, 1, 10_000, doc="clear_path: consecutive clear steps")
    max_steps: int = bounded(0, 0, doc="at most this many consecutive steps in the "
                             "avoidance state (0: no limit)")

    def __post_init__(self) -> None:
        if self.leave == "clear_path" and not self.latch:
            raise ConfigError("avoidance.leave: 'clear_path' holds f until the way is "
                              "clear; it needs avoidance.latch: true")

    @property
    def counts_clear(self) -> bool:
        """Whether the flag keeps a count of consecutive clear steps (static)."""
        return self.source != "none" and self.leave == "clear_path" and self.latch

    @property
    def counts_duration(self) -> bool:
        """Whether the flag keeps the avoidance state's duration (static)."""
        return self.source != "none" and self.max_steps > 0


class FlagState(NamedTuple):
    """The flag f ``[]`` bool and the counters the leave rule keeps (None when unused).

    Attributes:
      flag: f after this step.
      clear_count: ``[]`` int32, consecutive steps in the state with a clear path
        (``leave: clear_path``), else None.
      duration: ``[]`` int32, consecutive steps the state held, before the cap
        (``max_steps > 0``), else None.
    """

    flag: jax.Array
    clear_count: jax.Array | None = None
    duration: jax.Array | None = None


def initial_flag_state(cfg: AvoidanceConfig) -> FlagState:
    """f = 0 and the counters at 0 (those ``cfg`` keeps)."""
    zero = jnp.zeros((), jnp.int32)
    return FlagState(flag=jnp.zeros((), bool),
                     clear_count=zero if cfg.counts_clear else None,
                     duration=zero if cfg.counts_duration else None)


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


def path_clear(scene: Scene, position: jax.Array, target: jax.Array,
               cfg: AvoidanceConfig) -> jax.Array:
    """``[]`` bool: no obstacle of ``scene`` on the straight horizontal path from
    ``position`` towards ``target`` within ``clear_lookahead`` (nor before the target,
    when it is nearer). True straight above or below the target."""
    x_axis = jnp.array([1.0, 0.0, 0.0])  # any: the verdict is True straight above
    direction, dist = horizontal_direction(position, target, x_axis)
    look = jnp.minimum(cfg.clear_lookahead, dist)
    hit = cast_rays(scene, position, direction[None], cfg.clear_lookahead)[0]
    return (hit >= look) | (dist <= MIN_HORIZONTAL)


def next_flag(prev: FlagState, says_avoid: jax.Array, horizontal: jax.Array,
              clear: jax.Array | None, cfg: AvoidanceConfig) -> FlagState:
    """The flag and its counters after this step (the leave rule ``cfg.leave``, the cap
    ``cfg.max_steps``; both static).

    Args:
      prev: the state after the previous step (:func:`initial_flag_state` at reset).
      says_avoid: ``[]`` bool, this step's verdict of the source.
      horizontal: ``[7]`` horizontal range readings (m) (``latch``).
      clear: ``[]`` bool, :func:`path_clear` at this step (``clear_path``), else None.
    """
    if cfg.source == "none":
        return initial_flag_state(cfg)
    count = None
    if cfg.counts_clear:
        count = jnp.where(prev.flag & clear, prev.clear_count + 1, 0)
        held = says_avoid | (prev.flag & (count < cfg.clear_steps))
        count = jnp.where(held, count, 0)
    else:
        held = update_flag(prev.flag, says_avoid, horizontal, cfg)
    if not cfg.counts_duration:
        return FlagState(flag=held, clear_count=count)
    duration = jnp.where(held, prev.duration + 1, 0)
    return FlagState(flag=held & (duration <= cfg.max_steps), clear_count=count,
                     duration=duration)
