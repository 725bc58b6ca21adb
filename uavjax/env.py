"""The UAV navigation environment of the paper, for one UAV, pure and jittable.

``env = make_env("urban")``; ``state = env.reset(key)``; ``state = env.step(state, action)``.
Batch it with :func:`uavjax.wrappers.batch_env` (``vmap`` plus auto-reset, in one place).

Each step: the action (an acceleration in [−1, 1]³) updates the commanded velocity, the MJX
dynamics fly one 0.5 s control step, the swept sphere is tested against the scene,
the sensors are read at the new position, the avoidance flag is updated, and every reward
term is computed and reported in ``metrics`` as ``reward/<term>``. Each of these is a
pure function of :mod:`uavjax.env_stages`; :func:`build_env` composes them, and takes
replacements for some (``stages``).

Observations (SPEC §4), with φ = [heading (3), velocity / v_max (3)] and
ζ = [distance / initial distance, signed yaw error / 180°]:

* ``sensors``: [d₁…d₁₂ / range, φ, ζ] → 20 values;
* ``depth`` with an encoder ``raster [H, W] -> [40]``: [d₁ / range, c₁…c₄₀, φ, ζ] → 49;
  without one, the raster itself stands in for c (``1 + H·W + 8`` values), and the raw
  raster is always in ``info["depth"]``;
* with ``dynamics.action: ctbr`` (collective thrust + body rates, 4 actions), the
  attitude and body rates follow the features (``dynamics.attitude_features``: gravity
  in the body frame [3], body rates / ``quad_body_rate_max`` [3]): 6 more values
  (26 / 55); the velocity actions (``velocity_increment``, ``velocity_setpoint``, 3
  actions) keep the sizes above;
* with an avoidance source other than none, the flag f is appended (21 / 50 values).

Beyond the paper, ``obs_target_height: true`` appends Δz / ceiling to ζ: the paper's
observation says nothing about the target's height, so with a 10 m arrival radius and
targets 5–40 m high a memoryless policy cannot know whether to climb or descend.
``obs_bearing_reading: true`` appends the range along the target's bearing / range
(``sensors.bearing_reading``) to the features, before the flag: a control that gives a
baseline the reading the expert rule and the classifier use (issue 24).

Episodes end (``done``) on arrival within ``arrival_radius``, collision or leaving the
arena; ``truncated`` marks the time-out after ``max_steps`` (not a terminal state).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from uavjax import config as config_lib
from uavjax import motion as motion_lib
from uavjax import sensors as sensors_lib
from uavjax.avoidance import AvoidanceConfig
from uavjax.config import ConfigError, bounded
from uavjax.dynamics import (
    DynamicsConfig,
    DynParams,
    DynState,
    RandomizeConfig,
    attitude_features,
    make_dynamics,
    position,
    sample_params,
    velocity,
)
from uavjax.env_stages import (
    DEFAULT_STAGES,
    Avoidance,
    Classifier,
    Encoder,
    Events,
    ObsLayout,
    Sensing,
    Stages,
    arrived_along,
    avoidance_path_clear,
    avoidance_update,
    avoidance_verdict,
    broad_phase_grid,
    feature_size,
    no_avoidance,
    out_of_range,
    reset_metrics,
    sense,
    speed_limits,
    step_metrics,
    step_rewards,
    termination,
    with_flag,
)
from uavjax.env_stages import (
    METRIC_NAMES as METRIC_NAMES,  # re-exported: State.metrics' keys
)
from uavjax.fleet import MultiConfig
from uavjax.fleet import check as fleet_check
from uavjax.rewards import RewardConfig
from uavjax.scenes import Scene, SceneConfig, SpatialGrid, make_scene_fn
from uavjax.sensors import SensorConfig

OBS_MODES = ("sensors", "depth")
ACTION_SIZE = 3


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything an env is made of: ``configs/env.yaml`` ← preset ← overrides."""

    obs: str = bounded("sensors", choices=OBS_MODES)
    max_steps: int = bounded(600, 1, doc="time-out (truncation) after this many steps")
    arrival_radius: float = bounded(10.0, 0.0, lo_open=True, doc="(m)")
    uav_radius: float = bounded(0.5, 0.0, doc="collision sphere radius (m)")
    random_scene: bool = bounded(False, doc="draw a fresh scene every episode")
    obs_target_height: bool = bounded(
        False, doc="beyond the paper: append Δz / ceiling (target minus UAV altitude)")
    obs_bearing_reading: bool = bounded(
        False, doc="beyond the paper: append the range along the target's bearing / "
        "range (the classifier's extra reading) to the observation")
    num_uavs: int = bounded(
        1, 1, 4096, doc="UAVs per world (uavjax.multi; 1: this single-UAV env)")
    multi: MultiConfig = dataclasses.field(default_factory=MultiConfig)
    scene: SceneConfig = dataclasses.field(default_factory=SceneConfig)
    sensors: SensorConfig = dataclasses.field(default_factory=SensorConfig)
    dynamics: DynamicsConfig = dataclasses.field(default_factory=DynamicsConfig)
    randomize: RandomizeConfig = dataclasses.field(default_factory=RandomizeConfig)
    rewards: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    avoidance: AvoidanceConfig = dataclasses.field(default_factory=AvoidanceConfig)

    def __post_init__(self) -> None:
        av = self.avoidance
        if av.counts_clear and av.clear_lookahead > self.sensors.range:
            raise ConfigError(f"avoidance.clear_lookahead: {av.clear_lookahead} m is "
                              f"beyond the sensors' range ({self.sensors.range} m)")
        if self.num_uavs > 1 and (av.leave != "latch" or av.max_steps > 0):
            raise ConfigError("avoidance.leave / max_steps: several UAVs per world "
                              "(num_uavs > 1) take the latch without a cap only")
        if self.num_uavs > 1:  # uavjax.multi: one shared scene, UAVs placed apart
            if self.random_scene:
                raise ConfigError("random_scene: not with several UAVs per world "
                                  "(num_uavs > 1 shares one scene per world)")
            if self.scene.has_motion:
                raise ConfigError("num_uavs: several UAVs per world fly static scenes "
                                  "only (this scene has moving obstacles or traffic)")
            if self.randomize.enabled:
                raise ConfigError("randomize.enabled: not with several UAVs per world "
                                  "(num_uavs > 1)")
            if self.dynamics.action == "ctbr":
                raise ConfigError("dynamics.action: 'ctbr' is not with several UAVs "
                                  "per world (num_uavs > 1)")
            fleet_check(self.multi, self.num_uavs, self.scene.start_clear_radius,
                        self.uav_radius)


def env_config(scene: str | Path = "urban", overrides: Mapping[str, Any] | None = None,
               config: str | Path | None = None) -> EnvConfig:
    """Loads ``configs/env.yaml``, then the scene preset (or YAML path), then ``config``
    (a user YAML), then ``overrides`` (a nested mapping); validates once.
    """
    data = config_lib.load_yaml(config_lib.CONFIG_DIR / "env.yaml")
    path = config_lib.scene_source(scene)
    preset = config_lib.load_yaml(path)
    preset.setdefault("scene", {}).setdefault("name", path.stem)
    data = config_lib.merge(data, preset)
    if config is not None:
        data = config_lib.merge(data, config_lib.load_yaml(config))
    if overrides:
        data = config_lib.merge(data, overrides)
    return config_lib.from_dict(EnvConfig, data)


@struct.dataclass
class SimState:
    """The env's internal state for one UAV."""

    dyn: DynState
    v_cmd: jax.Array  # [3] commanded velocity ([4] thrust + body rates with ctbr)
    target: jax.Array  # [3]
    init_distance: jax.Array  # [] start–target distance (m)
    steps: jax.Array  # [] int32, steps taken this episode
    flag: jax.Array  # [] bool, avoidance flag f
    sec_target: jax.Array  # [3] secondary target
    sec_exists: jax.Array  # [] bool
    history: jax.Array  # [history, history_size] classifier feature vectors, newest last
    episode_return: jax.Array  # [] sum of rewards this episode
    key: jax.Array  # PRNG key for sensor noise and the next reset
    scene: Scene | None  # the episode's scene when ``random_scene``; else None
    # The episode's phase of each moving obstacle [K] (s), drawn at reset; None when
    # nothing moves (uavjax.motion).
    mover_phase: jax.Array | None = None
    # The episode's physics when ``randomize.enabled`` (drawn at reset); else None.
    params: DynParams | None = None
    # The episode's sensor noise levels when ``randomize`` draws them; else None.
    noise: sensors_lib.SensorNoise | None = None
    # Control latency (randomize.latency_steps high > 0): the last k_max + 1 commands,
    # newest first [k_max + 1, C], and this episode's k [] int32; else None.
    cmd_queue: jax.Array | None = None
    latency: jax.Array | None = None
    # The leave rule's counters (avoidance.FlagState): consecutive clear steps
    # (leave: clear_path) and the avoidance state's duration (max_steps > 0); else None.
    clear_count: jax.Array | None = None
    avoid_steps: jax.Array | None = None


@struct.dataclass
class State:
    """What ``reset`` and ``step`` return.

    Attributes:
      sim: internal :class:`SimState`.
      obs: ``[obs_size]`` observation.
      reward: ``[]`` reward of the last step (0 after reset).
      done: ``[]`` bool, terminal (arrival, collision, out of range).
      truncated: ``[]`` bool, time-out.
      metrics: ``{name: []}``: every reward term as ``reward/<term>`` and events.
      info: ``{name: array}``: position, target, flag, depth raster (depth mode), …
    """

    sim: SimState
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    metrics: dict[str, jax.Array]
    info: dict[str, jax.Array]


class Env(NamedTuple):
    """A single-UAV env as pure functions. ``reset(key) -> State``,
    ``step(State, action [3]) -> State``."""

    config: EnvConfig
    obs_size: int
    feature_size: int  # the observation's features (obs_size less the flag)
    history_size: int  # values in each classifier feature vector (SimState.history)
    action_size: int
    reset: Callable[[jax.Array], State]
    step: Callable[[State, jax.Array], State]
    scene: Scene  # the shared scene (the first episode's when random_scene)
    scene_fn: Callable[[jax.Array], Scene]
    # The shared scene's broad-phase grid (None with random scenes or no broad phase).
    grid: SpatialGrid | None = None
    # The moving obstacles (None when nothing moves), posed by motion.pose at
    # ``SimState.mover_phase`` and time steps · control_dt (the replay draws them).
    movers: motion_lib.Movers | None = None


def make_env(scene: str | Path = "urban", obs: str | None = None,
             dynamics: str | None = None,
             avoidance: str | Classifier | None = None, *,
             encoder: Encoder | None = None, config: str | Path | None = None,
             scene_key: jax.Array | None = None,
             overrides: Mapping[str, Any] | None = None,
             classifier_inputs: bool | None = None, **fields: Any) -> Env:
    """Builds the env (SPEC §2–§6).

    Args:
      scene: preset name (``urban``, ``rural``, ``forest``) or a YAML path.
      obs: ``sensors`` or ``depth`` (default from config: sensors).
      dynamics: ``point_mass`` or ``quadrotor`` (default point_mass).
      avoidance: ``none``, ``expert``, or a callable ``[history, F] -> P(avoidance)``.
      encoder: depth encoder ``[H, W] -> [40]`` for the 49-value depth observation.
      config: a YAML file merged over the preset.
      scene_key: PRNG key of the shared scene (default ``key(0)``).
      overrides: a nested mapping merged over the config, e.g.
        ``{"scene": {"trees": {"count": 0}}}`` (the only way to reach ``scene``).
      classifier_inputs: see :func:`build_env`.
      **fields: top-level config fields, e.g. ``max_steps=100`` or
        ``rewards={"kind": "progress"}``.
    """
    over: dict[str, Any] = config_lib.merge(dict(overrides or {}), fields)
    if obs is not None:
        over["obs"] = obs
    # A mapping for dynamics / avoidance is a section override, not a model name.
    if isinstance(dynamics, Mapping):
        over = config_lib.merge(over, {"dynamics": dynamics})
        dynamics = None
    if isinstance(avoidance, Mapping):
        over = config_lib.merge(over, {"avoidance": avoidance})
        avoidance = None
    if dynamics is not None:
        over = config_lib.merge(over, {"dynamics": {"model": dynamics}})
    classifier: Classifier | None = None
    if callable(avoidance):
        classifier, source = avoidance, "classifier"
    else:
        source = avoidance
    if source is not None:
        if source == "classifier":
            if classifier is None:
                raise ConfigError("avoidance: 'classifier' needs a callable; pass the "
                                  "classifier itself (see uavjax.classifier)")
        over = config_lib.merge(over, {"avoidance": {"source": source}})
    cfg = env_config(scene, over, config)
    return build_env(cfg, classifier=classifier, encoder=encoder, scene_key=scene_key,
                     classifier_inputs=classifier_inputs)


def build_env(cfg: EnvConfig, *, classifier: Classifier | None = None,
              encoder: Encoder | None = None,
              scene_key: jax.Array | None = None,
              classifier_inputs: bool | None = None,
              stages: Stages = DEFAULT_STAGES) -> Env:
    """Builds the env from a validated :class:`EnvConfig`: the stages of
    :mod:`uavjax.env_stages`, composed.

    ``SimState.history`` keeps the last ``avoidance.history`` feature vectors: the
    observation's features, then (``avoidance.bearing_reading``) the range along the
    target's bearing, when ``classifier_inputs`` — by default only if a classifier reads
    them (``avoidance.source == "classifier"``); ``python -m uavjax.collect`` asks for
    them explicitly. Without, the vectors are the observation's features and no extra
    ray is cast. ``Env.history_size`` says which. ``stages`` replaces stages by
    composition (``DEFAULT_STAGES._replace(collide=...)``).
    """
    if cfg.avoidance.source == "classifier" and classifier is None:
        raise ConfigError("avoidance.source: 'classifier' needs a classifier callable")
    dyn = make_dynamics(cfg.dynamics)
    scene_fn = make_scene_fn(cfg.scene)
    scene_key = jax.random.key(0) if scene_key is None else scene_key
    shared_scene = jax.jit(scene_fn)(scene_key)
    # Moving obstacles (None when nothing moves: then no step below changes).
    movers = motion_lib.make_movers(cfg.scene, jax.random.fold_in(scene_key, 21))
    sc, dc, rc, ac = cfg.sensors, cfg.dynamics, cfg.rewards, cfg.avoidance
    if classifier_inputs is None:
        classifier_inputs = ac.source == "classifier"
    # With the reading in the observation, the classifier's vector has it already.
    layout = ObsLayout(depth=cfg.obs == "depth", encoder=encoder,
                       target_height=cfg.obs_target_height,
                       bearing=(ac.bearing_reading and classifier_inputs
                                and not cfg.obs_bearing_reading),
                       obs_bearing=cfg.obs_bearing_reading)
    ctbr = dc.action == "ctbr"
    sensed = feature_size(layout, sc)  # the classifier's history keeps these
    size = sensed + 6 * int(ctbr)
    use_flag = ac.source != "none"
    history_size = sensed + int(layout.bearing)
    v_max = speed_limits(dc)
    # Random scenes have no grid: their broad phase measures every obstacle.
    grid = None if cfg.random_scene else broad_phase_grid(shared_scene, sc, dc,
                                                          cfg.uav_radius)

    rz = cfg.randomize
    k_max = rz.max_latency

    def observe(scene, local, pos, heading, vel, target, init_distance, key,
                noise) -> Sensing:
        return sense(scene, local, pos, heading, vel, target, init_distance, key, sc,
                     v_max, layout, ranges=stages.ranges, camera=stages.camera,
                     noise=noise)

    def draw_noise(key: jax.Array) -> sensors_lib.SensorNoise | None:
        """This episode's sensor noise levels (None unless randomised)."""
        if not rz.sensor_noise:
            return None
        k_range, k_depth = jax.random.split(key)

        def level(k, bounds, configured):
            if bounds[1] == 0.0:  # not randomised: as configured
                return jnp.float32(configured)
            return jax.random.uniform(k, (), jnp.float32, bounds[0], bounds[1])

        return sensors_lib.SensorNoise(
            range_std=level(k_range, rz.range_noise_std, sc.range_noise_std),
            depth_k=level(k_depth, rz.depth_noise_k, sc.depth_noise_k))

    # The command a UAV at rest holds: stop (velocity) or hover thrust (ctbr).
    rest_command = jnp.zeros(dc.command_size).at[0].set(
        dc.mass * dc.gravity if ctbr else 0.0)

    def features(seen: Sensing, d: DynState) -> jax.Array:
        """The observation's features: the sensed ones, then (ctbr) attitude, rates."""
        if not ctbr:
            return seen.features
        return jnp.concatenate([seen.features, attitude_features(d, dc)])

    def reset(key: jax.Array) -> State:
        """A fresh episode: the scene (if random), a new target, the UAV at the start."""
        k_scene, k_target, k_sense, k_next = jax.random.split(key, 4)
        # its own stream, so the other draws stay as they were without randomisation
        params = (sample_params(jax.random.fold_in(key, 7), dyn.params, cfg.randomize)
                  if cfg.randomize.enabled else None)
        noise = draw_noise(jax.random.fold_in(key, 8))
        queue = latency = None
        if k_max:
            queue = jnp.broadcast_to(rest_command, (k_max + 1, dc.command_size))
            latency = jax.random.randint(jax.random.fold_in(key, 9), (), rz.latency_steps[0],
                                         k_max + 1, jnp.int32)
        scene = scene_fn(k_scene) if cfg.random_scene else shared_scene
        scene_drawn = scene
        target = stages.target(scene, k_target, grid)
        start = scene.start
        init_distance = jnp.linalg.norm(target - start)
        d = dyn.init(start, jnp.zeros(3))
        local = stages.local_scene(scene, start, sc, grid=grid)
        phase = None
        if movers is not None:
            phase = motion_lib.draw_phase(movers, jax.random.fold_in(key, 21))
            moving = motion_lib.view(movers, phase, 0.0, 0.0, scene, local, start, start,
                                     sc, cfg.uav_radius)
            scene, local = moving.scene, moving.local
        seen = observe(scene, local, start, d.heading, jnp.zeros(3), target,
                       init_distance, k_sense, noise)
        history = jnp.broadcast_to(seen.history_features, (ac.history, history_size))
        says = avoidance_verdict(scene, start, target, history, ac, classifier)
        avoid = avoidance_update(no_avoidance(ac), says, start, d.heading, target,
                                 seen.readings[sensors_lib.HORIZONTAL], ac,
                                 avoidance_path_clear(local.scene, start, target, ac))
        sim = SimState(dyn=d, v_cmd=jnp.zeros(dc.command_size), target=target,
                       init_distance=init_distance, steps=jnp.zeros((), jnp.int32),
                       flag=avoid.flag, sec_target=avoid.sec_target,
                       sec_exists=avoid.sec_exists, history=history,
                       episode_return=jnp.zeros(()), key=k_next,
                       scene=scene_drawn if cfg.random_scene else None,
                       mover_phase=phase, params=params, noise=noise,
                       cmd_queue=queue, latency=latency, clear_count=avoid.clear_count,
                       avoid_steps=avoid.duration)
        return State(sim=sim, obs=with_flag(features(seen, d), avoid.flag, use_flag),
                     reward=jnp.zeros(()), done=jnp.zeros((), bool),
                     truncated=jnp.zeros((), bool), metrics=reset_metrics(),
                     info=step_info(sim, seen))

    def step(state: State, action: jax.Array) -> State:
        """One 0.5 s control step for ``action [A]`` (NaN/inf entries count as 0)."""
        sim = state.sim
        scene = shared_scene if sim.scene is None else sim.scene
        k_sense, k_next = jax.random.split(sim.key)
        v_cmd, nonfinite = stages.command(sim.v_cmd, action, dc)
        applied, queue = v_cmd, sim.cmd_queue
        if k_max:  # control latency: the command of `latency` steps ago
            queue = jnp.concatenate([v_cmd[None], sim.cmd_queue[:-1]])
            applied = queue[sim.latency]
        d = dyn.step(sim.dyn, applied, sim.params)
        p0, p1 = position(sim.dyn), position(d)
        local = stages.local_scene(scene, p1, sc, grid=grid,
                                   reach=jnp.linalg.norm(p1 - p0) + cfg.uav_radius)
        hit = stages.collide(local, p0, p1, cfg.uav_radius, broad_phase=sc.broad_phase)
        if movers is not None:
            t0 = sim.steps * dc.control_dt
            moving = motion_lib.view(movers, sim.mover_phase, t0, t0 + dc.control_dt,
                                     scene, local, p0, p1, sc, cfg.uav_radius, hit)
            scene, local, hit = moving.scene, moving.local, moving.collision
        events = Events(arrived=arrived_along(p0, p1, sim.target, cfg.arrival_radius),
                        collided=hit.hit, out_of_range=out_of_range(scene, p1))
        seen = observe(scene, local, p1, d.heading, velocity(d), sim.target,
                       sim.init_distance, k_sense, sim.noise)
        history = jnp.concatenate([sim.history[1:], seen.history_features[None]])
        says = avoidance_verdict(scene, p1, sim.target, history, ac, classifier)
        avoid = avoidance_update(Avoidance(sim.flag, sim.sec_target, sim.sec_exists,
                                           sim.clear_count, sim.avoid_steps),
                                 says, p1, d.heading, sim.target,
                                 seen.readings[sensors_lib.HORIZONTAL], ac,
                                 avoidance_path_clear(local.scene, p1, sim.target, ac))
        reward, terms = step_rewards(p0, p1, d.heading, sim.target, seen.navigation,
                                     avoid, events, rc)
        end = termination(events, sim.steps + 1, cfg.max_steps)
        new_sim = sim.replace(dyn=d, v_cmd=v_cmd, steps=sim.steps + 1, flag=avoid.flag,
                              sec_target=avoid.sec_target, sec_exists=avoid.sec_exists,
                              history=history, episode_return=sim.episode_return + reward,
                              key=k_next, cmd_queue=queue, clear_count=avoid.clear_count,
                              avoid_steps=avoid.duration)
        metrics = step_metrics(terms, events, end.truncated, avoid.flag, nonfinite,
                               seen.overflow | hit.overflow)
        return State(sim=new_sim, obs=with_flag(features(seen, d), avoid.flag, use_flag),
                     reward=reward, done=end.done, truncated=end.truncated,
                     metrics=metrics, info=step_info(new_sim, seen))

    return Env(config=cfg, obs_size=size + int(use_flag), feature_size=size,
               history_size=history_size, action_size=dc.action_size, reset=reset,
               step=step, scene=shared_scene, scene_fn=scene_fn, grid=grid,
               movers=movers)


def step_info(sim: SimState, seen: Sensing) -> dict[str, jax.Array]:
    """``State.info`` of ``sim`` and what was sensed there: position, velocity,
    heading, target, flag, secondary target, ranges, counters, depth raster."""
    info = {"position": position(sim.dyn), "velocity": velocity(sim.dyn),
            "heading": sim.dyn.heading, "target": sim.target,
            "init_distance": sim.init_distance, "flag": sim.flag,
            "sec_target": sim.sec_target, "ranges": seen.readings,
            "steps": sim.steps, "episode_return": sim.episode_return}
    if seen.raster is not None:
        info["depth"] = seen.raster
    return info
