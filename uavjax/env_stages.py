"""The stages of the env's reset and step, as module-level pure functions for one UAV.

:func:`uavjax.env.build_env` composes them; benchmarks and tests call them alone. Each
takes explicit inputs — the scene it works on, the broad-phase grid, the config sections
it needs, the PRNG key — and returns named outputs. The stages a caller may replace
(the action interface, target draws, broad phase, collision, range sensors, camera) form
a :class:`Stages` bundle, so a variant is made by composition::

    env = build_env(cfg, stages=DEFAULT_STAGES._replace(collide=ground_only))

One step, top to bottom (``build_env``'s ``step``):

1. ``stages.command``: the action → the dynamics' command (``dynamics.action``:
   velocity increments, velocity set-points, or collective thrust + body rates),
   then ``dyn.step`` flies the control step from p0 to p1;
2. ``stages.local_scene``: one broad phase around p1 (:class:`LocalScene`), shared by
   the range sensors and the collision test;
3. ``stages.collide`` (swept sphere and its overflow check), :func:`out_of_range` and
   :func:`arrived_along` → :class:`Events`;
4. :func:`sense`: range sensors, depth camera and encoder, φ and ζ (:func:`navigation`),
   the bearing reading → :class:`Sensing`;
5. :func:`avoidance_verdict`, :func:`avoidance_path_clear` and
   :func:`avoidance_update`: the flag f and the secondary target (:class:`Avoidance`);
6. :func:`step_rewards`, :func:`termination`, :func:`step_metrics`.

Static choices (depth or sensors, encoder, bearing reading, avoidance source, grid or
not) are Python values fixed when the env is built: :class:`ObsLayout`, the config
sections, ``LocalScene.nearest_first``.

Made to take what comes next without rewriting a stage:

* moving obstacles: no stage closes over a scene; each gets the scene as the UAV sees it
  at this step, so the env can pass the scene as posed at time t. A collision stage
  for moving obstacles takes the local scene posed at t and at t + dt and replaces
  ``stages.collide``.
* several UAVs per world: every stage is a function of one UAV's arrays, for a
  multi-UAV env to ``vmap``; mutual sensing adds the other UAVs to
  ``LocalScene.scene`` before :func:`sense`.
* per-env parameters as data: the numeric constants the env owns (UAV radius, arrival
  radius, speed scale, episode length) are arguments and may be traced arrays, so a
  ``vmap`` over them needs no new stage; the config sections (sensors, rewards,
  avoidance) are passed in, never closed over, so a params pytree can take a section's
  place (the fields that pick code — reward kind, flag source, noise on or off,
  capacities — stay static).
* other action interfaces: ``dynamics.command`` picks one by ``DynamicsConfig.action``
  (velocity set-points, collective thrust + body rates, whose dynamics step takes the
  4-value command); a new one is another ``stages.command``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from uavjax import sensors as sensors_lib
from uavjax.avoidance import (
    AvoidanceConfig,
    FlagState,
    expert_says_avoid,
    initial_flag_state,
    next_flag,
    path_clear,
    select_secondary,
    signed_angle_deg,
)
from uavjax.collision import box_sdf, cylinder_sdf, swept_sphere
from uavjax.dynamics import DynamicsConfig
from uavjax.dynamics import command as dynamics_command
from uavjax.rewards import RewardConfig, step_reward
from uavjax.scenes import (
    Scene,
    SpatialGrid,
    build_grid,
    head,
    nearby,
    nearby_in_grid,
    sample_target,
)
from uavjax.sensors import SensorConfig

#: Number of range sensors (SPEC §3).
NUM_RANGE = sensors_lib.NUM_RANGE_SENSORS
#: Obstacles (boxes, and cylinders apiece) the swept-sphere test takes from the shared broad
#: phase: the nearest ones. Exact unless more lie within one step's reach of the UAV.
COLLISION_CAPACITY = 8
#: Size of the depth encoder's code (SPEC §8).
CODE_SIZE = 40
#: φ (heading 3, velocity 3) and ζ (distance, yaw): the navigation features.
NAV_SIZE = 8

#: Every key of ``State.metrics``: reward terms, then per-step events (0/1).
METRIC_NAMES = tuple(
    [f"reward/{k}" for k in ("yaw", "sec", "wander", "height", "progress", "arrival",
                             "collision", "out_of_range")]
    + ["arrived", "collided", "out_of_range", "timeout", "avoiding", "nonfinite_action",
       "broadphase_overflow"])

Classifier = Callable[[jax.Array], jax.Array]  # [history, F] -> P(avoidance) []
Encoder = Callable[[jax.Array], jax.Array]  # [H, W] -> [40]


# --------------------------------------------------------------------------- broad phase


@struct.dataclass
class LocalScene:
    """What one broad phase around the UAV leaves for the range sensors and collision.

    Attributes:
      scene: the nearest ``max_boxes`` boxes and ``max_cylinders`` cylinders within
        reach, nearest first, when ``nearest_first``; else the whole scene.
      overflow: ``[]`` bool, more obstacles within reach than the capacity.
      nearest_first: static: whether the scene was cut down (and sorted) at all.
    """

    scene: Scene
    overflow: jax.Array
    nearest_first: bool = struct.field(pytree_node=False)


def broad_phase_cuts(scene: Scene, cfg: SensorConfig) -> bool:
    """Whether the broad phase cuts ``scene`` down (static: scenes within the sensors'
    capacity are used whole)."""
    return cfg.broad_phase and (scene.num_boxes > cfg.max_boxes
                                or scene.num_cylinders > cfg.max_cylinders)


def broad_phase_grid(scene: Scene, sensors: SensorConfig, dynamics: DynamicsConfig,
                     uav_radius: float) -> SpatialGrid | None:
    """The :class:`SpatialGrid` of a concrete scene shared by all envs, or None when the
    broad phase does not cut it.

    Each cell lists every obstacle within the sensor range plus two full-speed steps,
    so :func:`local_scene` looks obstacles up instead of measuring all of them.
    """
    if not broad_phase_cuts(scene, sensors):
        return None
    step_reach = (2 * float(jnp.hypot(dynamics.v_max_horizontal, dynamics.v_max_vertical))
                  * dynamics.control_dt + uav_radius)
    return build_grid(scene, sensors.range + step_reach)


def local_scene(scene: Scene, position: jax.Array, cfg: SensorConfig, *,
                reach: float | jax.Array = 0.0,
                grid: SpatialGrid | None = None) -> LocalScene:
    """One broad phase per step, shared by the range sensors and the collision test.

    Args:
      scene: the scene as the UAV sees it now.
      position: ``[3]`` the UAV's position (m).
      cfg: sensor config: range and capacities.
      reach: ``[]`` radius to cover when longer than the sensor range (m).
      grid: the scene's grid (:func:`broad_phase_grid`), or None to measure every
        obstacle (``scenes.nearby``).

    Returns:
      The nearest ``cfg.max_boxes`` / ``cfg.max_cylinders`` obstacles within
      ``max(cfg.range, reach)`` of ``position``, nearest first, and the overflow flag.
    """
    if not broad_phase_cuts(scene, cfg):
        return LocalScene(scene=scene, overflow=jnp.zeros((), bool), nearest_first=False)
    radius = jnp.maximum(cfg.range, reach)
    if grid is None:
        sub, over = nearby(scene, position, radius, cfg.max_boxes, cfg.max_cylinders)
    else:
        sub, over = nearby_in_grid(scene, grid, position, radius, cfg.max_boxes,
                                   cfg.max_cylinders)
    return LocalScene(scene=sub, overflow=over, nearest_first=True)


# --------------------------------------------------------------------------- events


class Collision(NamedTuple):
    """``hit []`` bool: the swept sphere touched an obstacle or the ground;
    ``overflow []`` bool: obstacles within reach were left untested."""

    hit: jax.Array
    overflow: jax.Array


def collide(local: LocalScene, p0: jax.Array, p1: jax.Array,
            radius: float | jax.Array, *, broad_phase: bool = True) -> Collision:
    """The swept sphere ``p0 [3] → p1 [3]`` against the obstacles of ``local`` (around p1).

    A cut ``local`` (nearest first) is tested on its ``COLLISION_CAPACITY`` nearest boxes
    and cylinders: every obstacle the sphere can touch lies within |p1 − p0| + radius
    of p1, so ``overflow`` is set when the next nearest of a kind does too. A whole scene
    is tested with ``swept_sphere``'s own broad phase (``broad_phase``).
    """
    if not local.nearest_first:
        hit, _ = swept_sphere(local.scene, p0, p1, radius, broad_phase=broad_phase,
                              first_contact=False)
        return Collision(hit=hit, overflow=jnp.zeros((), bool))
    c = COLLISION_CAPACITY
    scene = local.scene
    hit, _ = swept_sphere(head(scene, c, c), p0, p1, radius, broad_phase=False,
                          first_contact=False)
    reach = jnp.linalg.norm(p1 - p0) + radius
    over = jnp.zeros((), bool)
    if scene.num_boxes > c:
        yaw = None if scene.box_yaw is None else scene.box_yaw[c]
        over = over | (scene.box_valid[c] & (
            box_sdf(p1, scene.box_center[c], scene.box_half[c], yaw) <= reach))
    if scene.num_cylinders > c:
        base = None if scene.cyl_base is None else scene.cyl_base[c]
        over = over | (scene.cyl_valid[c] & (cylinder_sdf(
            p1, scene.cyl_center[c], scene.cyl_radius[c], scene.cyl_height[c],
            base) <= reach))
    return Collision(hit=hit, overflow=over)


def out_of_range(scene: Scene, position: jax.Array) -> jax.Array:
    """``[]`` bool: ``position [3]`` is outside the arena or above its ceiling."""
    return (jnp.any(jnp.abs(position[:2]) > scene.arena_half)
            | (position[2] > scene.ceiling))


def arrived_along(p0: jax.Array, p1: jax.Array, target: jax.Array,
                  radius: float | jax.Array) -> jax.Array:
    """``[]`` bool: the segment ``p0 [3] → p1 [3]`` comes within ``radius`` of ``target``
    (its closest point, so a fast UAV cannot fly through the arrival sphere)."""
    seg = p1 - p0
    t = jnp.clip(jnp.dot(target - p0, seg) / jnp.maximum(jnp.dot(seg, seg), 1e-9),
                 0.0, 1.0)
    return jnp.linalg.norm(p0 + t * seg - target) < radius


class Events(NamedTuple):
    """This step's episode-ending events, each ``[]`` bool."""

    arrived: jax.Array
    collided: jax.Array
    out_of_range: jax.Array


# --------------------------------------------------------------------------- sensing


class ObsLayout(NamedTuple):
    """What the feature vector holds (static, fixed when the env is built).

    Attributes:
      depth: depth mode, [d₁ / range, code, φ, ζ]; else [d₁…d₁₂ / range, φ, ζ].
      encoder: ``[H, W] -> [40]`` depth code; None: the raster itself stands in.
      target_height: ζ ends with Δz / ceiling.
      bearing: the classifier's vector ends with the bearing reading / range.
      obs_bearing: the observation's features end with the bearing reading / range
        (``EnvConfig.obs_bearing_reading``, a control for the -H models; issue 24).
    """

    depth: bool = False
    encoder: Encoder | None = None
    target_height: bool = False
    bearing: bool = False
    obs_bearing: bool = False


def feature_size(layout: ObsLayout, cfg: SensorConfig) -> int:
    """The observation's features (without flag or the classifier's bearing reading):
    ``F``."""
    if layout.depth:
        code = CODE_SIZE if layout.encoder is not None else (cfg.depth_height
                                                              * cfg.depth_width)
        size = 1 + code + NAV_SIZE
    else:
        size = NUM_RANGE + NAV_SIZE
    return size + int(layout.target_height) + int(layout.obs_bearing)


class Navigation(NamedTuple):
    """φ ``[6]``, ζ ``[2]`` (``[3]`` with the target's height), and the distance ``[]``
    (m) and signed yaw ``[]`` (°) to the target they are made of."""

    phi: jax.Array
    zeta: jax.Array
    distance: jax.Array
    yaw: jax.Array


def speed_limits(cfg: DynamicsConfig) -> jax.Array:
    """``[3]`` the speed limit along x, y, z (m/s): φ's velocity scale."""
    return jnp.array([cfg.v_max_horizontal, cfg.v_max_horizontal, cfg.v_max_vertical])


def navigation(position: jax.Array, heading: jax.Array, velocity: jax.Array,
               target: jax.Array, init_distance: jax.Array, v_max: jax.Array,
               ceiling: jax.Array, *, target_height: bool = False) -> Navigation:
    """SPEC §4's φ = [heading, velocity / v_max] and ζ = [distance / initial distance,
    yaw / 180°] (then Δz / ceiling with ``target_height``).

    Args:
      position, heading, velocity, target: ``[3]`` each.
      init_distance: ``[]`` start–target distance (m).
      v_max: ``[3]`` speed limits per axis (m/s).
      ceiling: ``[]`` the arena's ceiling (m).
      target_height: static: append Δz / ceiling.
    """
    to_target = target - position
    dist = jnp.linalg.norm(to_target)
    yaw = signed_angle_deg(heading, to_target)
    phi = jnp.concatenate([heading, velocity / v_max])
    zeta = [dist / jnp.maximum(init_distance, 1e-6), yaw / 180.0]
    if target_height:
        zeta.append(to_target[2] / ceiling)
    return Navigation(phi=phi, zeta=jnp.stack(zeta), distance=dist, yaw=yaw)


def range_sensors(scene: Scene, position: jax.Array, heading: jax.Array,
                  cfg: SensorConfig, key: jax.Array | None,
                  noise: sensors_lib.SensorNoise | None = None) -> jax.Array:
    """The 12 range readings ``[12]`` (m) of ``sensors.range_readings`` (whose overflow
    flag is always False for 12 rays, cast by brute force over ``scene``); ``noise``
    the per-env noise levels (domain randomisation)."""
    readings, _ = sensors_lib.range_readings(scene, position, heading, cfg, key, noise)
    return readings


class Sensing(NamedTuple):
    """What the UAV senses at one position.

    Attributes:
      features: ``[F]`` the observation's features (no flag), finite.
      history_features: ``[F]``, or ``[F + 1]`` ending with the bearing reading / range
        (``ObsLayout.bearing``): the classifier's feature vector.
      readings: ``[12]`` range readings (m).
      raster: ``[H, W]`` depth raster in [0, 1] (depth mode), else None.
      overflow: ``[]`` bool, a broad phase (the local scene's, the camera's) overflowed.
      navigation: φ, ζ and the distance and yaw to the target.
    """

    features: jax.Array
    history_features: jax.Array
    readings: jax.Array
    raster: jax.Array | None
    overflow: jax.Array
    navigation: Navigation


def sense(scene: Scene, local: LocalScene, position: jax.Array, heading: jax.Array,
          velocity: jax.Array, target: jax.Array, init_distance: jax.Array,
          key: jax.Array, cfg: SensorConfig, v_max: jax.Array, layout: ObsLayout, *,
          ranges: Callable[..., jax.Array] = range_sensors,
          camera: Callable[..., tuple[jax.Array, jax.Array]]
          = sensors_lib.depth_raster_with_overflow,
          noise: sensors_lib.SensorNoise | None = None) -> Sensing:
    """Range sensors, depth camera and encoder, φ, ζ, the bearing reading (SPEC §3–§4).

    ``local`` (:func:`local_scene` at ``position``) serves the range sensors and the
    bearing reading; the depth camera, with its longer rays, runs its own broad phase on
    ``scene``. ``ranges`` and ``camera`` are the stages that read them (``Stages``).
    The bearing reading draws its noise from its own key, so the sensors' is unchanged.
    ``noise`` (per-env levels, ``sensors.SensorNoise``) goes to both stages when given
    (the bearing reading keeps the configured noise).
    """
    k_range, k_depth = jax.random.split(key)
    extra = {} if noise is None else {"noise": noise}
    readings = ranges(local.scene, position, heading, cfg, k_range, **extra)
    nav = navigation(position, heading, velocity, target, init_distance, v_max,
                     scene.ceiling, target_height=layout.target_height)
    overflow = local.overflow
    raster = None
    if layout.depth:
        raster, depth_overflow = camera(scene, position, heading, cfg, k_depth, **extra)
        overflow = overflow | depth_overflow
        code = (layout.encoder(raster) if layout.encoder is not None
                else raster.reshape(-1))
        feats = jnp.concatenate([readings[:1] / cfg.range, code, nav.phi, nav.zeta])
    else:
        feats = jnp.concatenate([readings / cfg.range, nav.phi, nav.zeta])
    if layout.bearing or layout.obs_bearing:
        bearing = sensors_lib.bearing_reading(local.scene, position, heading, target, cfg,
                                              jax.random.fold_in(k_range, 1))
    if layout.obs_bearing:
        feats = jnp.concatenate([feats, bearing[None] / cfg.range])
    size = feats.shape[0]
    if layout.bearing:
        feats = jnp.concatenate([feats, bearing[None] / cfg.range])
    vec = jnp.nan_to_num(feats.astype(jnp.float32), nan=0.0, posinf=1.0, neginf=-1.0)
    return Sensing(features=vec[:size], history_features=vec, readings=readings,
                   raster=raster, overflow=overflow, navigation=nav)


def with_flag(features: jax.Array, flag: jax.Array, use_flag: bool) -> jax.Array:
    """The observation: ``features [F]``, then the flag f when ``use_flag`` (static)."""
    if use_flag:
        return jnp.concatenate([features, flag.astype(jnp.float32)[None]])
    return features


# --------------------------------------------------------------------------- avoidance


class Avoidance(NamedTuple):
    """The avoidance state (SPEC §6): ``flag []`` bool, ``sec_target [3]``, and
    ``sec_exists []`` bool (whether a horizontal sensor was free to pick it); the leave
    rule's counters ``clear_count``, ``duration`` (``avoidance.FlagState``; None unless
    the config keeps them)."""

    flag: jax.Array
    sec_target: jax.Array
    sec_exists: jax.Array
    clear_count: jax.Array | None = None
    duration: jax.Array | None = None


def no_avoidance(cfg: AvoidanceConfig | None = None) -> Avoidance:
    """The avoidance state before an episode's first verdict (with the counters
    ``cfg`` keeps at 0)."""
    counts = initial_flag_state(cfg) if cfg is not None else FlagState(None)
    return Avoidance(flag=jnp.zeros((), bool), sec_target=jnp.zeros(3),
                     sec_exists=jnp.zeros((), bool), clear_count=counts.clear_count,
                     duration=counts.duration)


def avoidance_path_clear(scene: Scene, position: jax.Array, target: jax.Array,
                         cfg: AvoidanceConfig) -> jax.Array | None:
    """``[]`` bool, the way to the target clear within the look-ahead
    (``avoidance.path_clear`` on ``scene``, the local scene), when ``leave:
    clear_path`` reads it; else None (static)."""
    if not cfg.counts_clear:
        return None
    return path_clear(scene, position, target, cfg)


def avoidance_verdict(scene: Scene, position: jax.Array, target: jax.Array,
                      history: jax.Array, cfg: AvoidanceConfig,
                      classifier: Classifier | None = None) -> jax.Array:
    """``[]`` bool: the flag source's verdict (``cfg.source``, static) on this step.

    ``expert``: SPEC §9's rule on the true ``scene``; ``classifier``: P(avoidance) of
    ``history [history, history_size]`` above the threshold; ``none``: False.
    """
    if cfg.source == "expert":
        return expert_says_avoid(scene, position, target, cfg)
    if cfg.source == "classifier":
        return classifier(history) > cfg.threshold
    return jnp.zeros((), bool)


def avoidance_update(prev: Avoidance, says_avoid: jax.Array, position: jax.Array,
                     heading: jax.Array, target: jax.Array, horizontal: jax.Array,
                     cfg: AvoidanceConfig, clear: jax.Array | None = None) -> Avoidance:
    """The flag after this step's verdict (``avoidance.next_flag``: the leave rule and
    the cap), and the secondary target: chosen on entering avoidance, once the previous
    one is reached, and while there is none.

    ``horizontal [7]`` are the horizontal range readings (m) at ``position``; ``clear``
    is :func:`avoidance_path_clear` there (``leave: clear_path``).
    """
    fs = next_flag(FlagState(prev.flag, prev.clear_count, prev.duration), says_avoid,
                   horizontal, clear, cfg)
    flag = fs.flag
    new_sec, new_ok = select_secondary(position, heading, target, horizontal, cfg)
    reached = jnp.linalg.norm((prev.sec_target - position)[:2]) < cfg.sec_reached_radius
    renew = (flag & ~prev.flag) | reached | ~prev.sec_exists
    return Avoidance(flag=flag, sec_target=jnp.where(renew, new_sec, prev.sec_target),
                     sec_exists=jnp.where(renew, new_ok, prev.sec_exists),
                     clear_count=fs.clear_count, duration=fs.duration)


# --------------------------------------------------------------------------- outcome


def step_rewards(p0: jax.Array, p1: jax.Array, heading: jax.Array, target: jax.Array,
                 nav: Navigation, avoid: Avoidance, events: Events, cfg: RewardConfig
                 ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The step's reward ``[]`` (non-finite → 0) and every term by name (SPEC §5–§6).

    ``p0``, ``p1``: positions before and after the step; ``nav``: :func:`navigation`
    at ``p1``; ``avoid``: the avoidance state after the step.
    """
    s_yaw = signed_angle_deg(heading, avoid.sec_target - p1)
    sec_dist = {}
    if cfg.sec_kind == "progress":  # horizontal, as the secondary target is reached
        sec_dist = {"sec_dist_before": jnp.linalg.norm((avoid.sec_target - p0)[:2]),
                    "sec_dist_after": jnp.linalg.norm((avoid.sec_target - p1)[:2])}
    reward, terms = step_reward(
        yaw_deg=nav.yaw, distance=nav.distance, dz=p1[2] - target[2], s_yaw_deg=s_yaw,
        has_sec_target=avoid.sec_exists, avoiding=avoid.flag,
        dist_before=jnp.linalg.norm(target - p0), arrived=events.arrived,
        collided=events.collided, out_of_range=events.out_of_range, cfg=cfg, **sec_dist)
    return jnp.nan_to_num(reward, nan=0.0, posinf=0.0, neginf=0.0), terms


class Termination(NamedTuple):
    """``done []``: terminal (arrival, collision, out of range); ``truncated []``: the
    time-out of a step that is not terminal."""

    done: jax.Array
    truncated: jax.Array


def termination(events: Events, steps: jax.Array,
                max_steps: int | jax.Array) -> Termination:
    """Whether the episode ends after this step: ``steps []`` taken so far."""
    done = events.collided | events.out_of_range | events.arrived
    return Termination(done=done, truncated=(steps >= max_steps) & ~done)


def step_metrics(terms: dict[str, jax.Array], events: Events, truncated: jax.Array,
                 avoiding: jax.Array, nonfinite: jax.Array, overflow: jax.Array
                 ) -> dict[str, jax.Array]:
    """``State.metrics`` (``METRIC_NAMES``): the reward terms as ``reward/<term>``, then
    this step's events as 0/1. An arrival that also collides or leaves the arena is not
    counted as one, nor is leaving the arena while colliding."""
    metrics = {f"reward/{k}": v for k, v in terms.items()}
    arrived, collided, out = events
    metrics.update({
        "arrived": (arrived & ~collided & ~out).astype(jnp.float32),
        "collided": collided.astype(jnp.float32),
        "out_of_range": (out & ~collided).astype(jnp.float32),
        "timeout": truncated.astype(jnp.float32),
        "avoiding": avoiding.astype(jnp.float32),
        "nonfinite_action": nonfinite.astype(jnp.float32),
        "broadphase_overflow": overflow.astype(jnp.float32),
    })
    return metrics


def reset_metrics() -> dict[str, jax.Array]:
    """``State.metrics`` after a reset: every name of ``METRIC_NAMES`` at 0."""
    return {n: jnp.zeros((), jnp.float32) for n in METRIC_NAMES}


# --------------------------------------------------------------------------- composition


class Stages(NamedTuple):
    """The stages of :func:`uavjax.env.build_env` that a caller may replace.

    A replacement keeps the signature; ``DEFAULT_STAGES._replace(collide=f)`` changes
    that stage and nothing else.

    Attributes:
      command: ``(command [C], action [A], DynamicsConfig) -> (command [C],
        nonfinite [])``, the action interface of ``DynamicsConfig.action``
        (``dynamics.command``: velocity increments ``command_update``, the default,
        ``setpoint_command``, ``ctbr_command``; C = A = 3, or 4 for ctbr).
      target: ``(scene, key, grid | None) -> target [3]`` (``scenes.sample_target``).
      local_scene: :func:`local_scene`'s signature.
      collide: :func:`collide`'s signature.
      ranges: ``(scene, position [3], heading [3], SensorConfig, key) -> [12]``
        (:func:`range_sensors`).
      camera: ``(scene, position [3], heading [3], SensorConfig, key) ->
        (raster [H, W], overflow [])`` (``sensors.depth_raster_with_overflow``).
    """

    command: Callable[..., tuple[jax.Array, jax.Array]]
    target: Callable[..., jax.Array]
    local_scene: Callable[..., LocalScene]
    collide: Callable[..., Collision]
    ranges: Callable[..., jax.Array]
    camera: Callable[..., tuple[jax.Array, jax.Array]]


#: The env as SPEC describes it.
DEFAULT_STAGES = Stages(command=dynamics_command, target=sample_target,
                        local_scene=local_scene, collide=collide, ranges=range_sensors,
                        camera=sensors_lib.depth_raster_with_overflow)
