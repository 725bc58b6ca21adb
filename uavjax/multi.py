"""Several UAVs in one world (``env.num_uavs = M``): shared airspace, mutual sensing,
UAV–UAV collisions, and one UAV restarting alone while the others fly on.

``menv = build_multi_env(cfg)``; ``state = menv.reset(keys [M])`` (one world, ``State``
with a leading ``[M]``); ``state = menv.step(state, actions [M, 3])``. Batch worlds with
:func:`batch_multi_env`, which lays the ``W`` worlds' UAVs out as ``W·M`` rows (world
major) so that the training loop, replay buffer and agents see one row per UAV, as they
see one row per env of :func:`uavjax.wrappers.batch_env`.

Each UAV runs the stages of :mod:`uavjax.env_stages` exactly as the single-UAV env does,
with three additions:

* *mutual sensing* (``multi.mutual_sensing``): the other UAVs, at their new positions,
  are spheres of ``uav_radius`` to the range sensors and the depth camera
  (:func:`uavjax.spheres.ray_spheres`, merged before noise). The expert avoidance rule,
  the classifier's bearing reading and the broad phase see the scene only;
* *UAV–UAV collision* (``multi.mutual_collision``): every pair's spheres swept along their
  control-step segments (:func:`uavjax.spheres.swept_pair_contact`); both UAVs collide,
  take the collision penalty and end. ``metrics["uav_collided"]`` and
  ``metrics["scene_collided"]`` tell them apart (``collided`` is either);
* *neighbours* (``multi.neighbours = K``): the observation ends with ``7·K`` values, for
  the K nearest other UAVs within ``neighbour_range``: [present, Δp / range (3),
  Δv / (2·v_max) (3)], zeros for absent ones.

Starts and targets: :mod:`uavjax.fleet` (``multi.task``: random or swap, kept
``multi.separation`` apart). ``info["active"]`` says which UAVs fly: without auto-reset a
UAV whose episode ended is frozen (its last state kept), no longer sensed and no longer
collides. With auto-reset (:func:`batch_multi_env`) it restarts alone, placed against
the others where they are, and its observation is that of its fresh start, with every
other UAV where it then is: the UAVs of its world that restart on the same step are
all placed first, then all observe (``MultiEnv.place``, then ``MultiEnv.spawn``). The
UAVs that fly on are untouched by the restart: their observation of that step shows
the restarted UAV where its episode ended, the next one at its new start.

With ``M = 1`` and ``multi.start_radius = 0`` the rows are those of ``batch_env`` over
the single-UAV env (tests/test_multi.py). ``num_uavs: 1`` (the default) does not build
this env at all: training and evaluation run the single-UAV env unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavjax import fleet, spheres
from uavjax import sensors as sensors_lib
from uavjax.config import ConfigError
from uavjax.dynamics import make_dynamics, position, velocity
from uavjax.env import Env, EnvConfig, SimState, State, build_env, step_info
from uavjax.env_stages import (
    DEFAULT_STAGES,
    Avoidance,
    Classifier,
    Encoder,
    Events,
    ObsLayout,
    Stages,
    arrived_along,
    avoidance_update,
    avoidance_verdict,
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
from uavjax.scenes import Scene, SpatialGrid
from uavjax.wrappers import BatchEnv, batch_env, reset_slots_for, write_fresh

#: Values per observed neighbour: present, Δp / range (3), Δv / (2 v_max) (3).
NEIGHBOUR_SIZE = 7
#: Metrics the multi-UAV env adds to ``env_stages.METRIC_NAMES``.
MULTI_METRICS = ("uav_collided", "scene_collided")


class MultiEnv(NamedTuple):
    """One world of ``num_uavs`` UAVs as pure functions.

    ``reset(keys [M]) -> State [M]``; ``step(State [M], actions [M, 3]) -> State [M]``;
    ``respawn(State [M], i) -> State``: UAV i's fresh episode, placed against the others,
    which is ``spawn(world, i, *place(world, i))``: ``place`` draws UAV i's
    (start [3], target [3]) apart from the other active UAVs of ``world``, ``spawn``
    starts its episode there, observing the other active UAVs where ``world`` has
    them. ``obs_size`` counts the neighbours' values; ``base`` is the single-UAV env
    whose stages, scene and grid every UAV shares.
    """

    config: EnvConfig
    base: Env
    num_uavs: int
    obs_size: int
    feature_size: int
    history_size: int
    action_size: int
    reset: Callable[[jax.Array], State]
    step: Callable[[State, jax.Array], State]
    respawn: Callable[[State, jax.Array], State]  # (world [M], i []) -> State of UAV i
    place: Callable[[State, jax.Array], tuple[jax.Array, jax.Array]]
    spawn: Callable[[State, jax.Array, jax.Array, jax.Array], State]
    scene: Scene
    grid: SpatialGrid | None


def neighbour_features(pos: jax.Array, vel: jax.Array, others_pos: jax.Array,
                       others_vel: jax.Array, others: jax.Array, count: int,
                       reach: float, v_max: jax.Array) -> jax.Array:
    """``[7·count]``: the nearest ``count`` counted UAVs within ``reach``, nearest first.

    ``pos``, ``vel``: ``[3]`` this UAV; ``others_pos``, ``others_vel``: ``[M, 3]``;
    ``others [M]`` bool. Each block is [1, Δp / reach, Δv / (2·v_max)]; zeros when
    fewer UAVs are in reach.
    """
    if count == 0:
        return jnp.zeros((0,), jnp.float32)
    m = others_pos.shape[0]
    if m < count:  # pad with absent UAVs so top_k has enough to choose from
        pad = count - m
        others_pos = jnp.concatenate([others_pos, jnp.zeros((pad, 3))])
        others_vel = jnp.concatenate([others_vel, jnp.zeros((pad, 3))])
        others = jnp.concatenate([others, jnp.zeros(pad, bool)])
    rel = others_pos - pos
    dist = jnp.linalg.norm(rel, axis=-1)
    present = others & (dist <= reach)
    _, idx = jax.lax.top_k(-jnp.where(present, dist, jnp.inf), count)
    block = jnp.concatenate([present[idx, None].astype(jnp.float32), rel[idx] / reach,
                             (others_vel[idx] - vel) / (2.0 * v_max)], -1)
    return (block * present[idx, None]).reshape(-1).astype(jnp.float32)


def _with_spheres(ranges: Callable, camera: Callable, centers: jax.Array,
                  valid: jax.Array, radius: float):
    """The ``ranges`` and ``camera`` stages with the other UAVs as spheres: the scene's
    exact readings, then the nearer sphere, then the sensors' noise (so it is drawn once,
    from the stage's own key, as without spheres)."""

    def ranges_with(scene, pos, heading, cfg, key):
        exact = ranges(scene, pos, heading, cfg, None)
        dirs = sensors_lib.sensor_directions(heading)
        near = spheres.ray_spheres(pos, dirs, centers, radius, valid, cfg.range)
        return sensors_lib._corrupt(jnp.minimum(exact, near), cfg.range, cfg, key)

    def camera_with(scene, pos, heading, cfg, key):
        raster, overflow = camera(scene, pos, heading, cfg, None)
        local, cos = sensors_lib._camera_local(cfg)
        dirs = sensors_lib._to_world(local, heading)
        dist = spheres.ray_spheres(pos, dirs, centers, radius, valid,
                                   cfg.depth_ray_range)
        planar = jnp.minimum(dist * jnp.asarray(cos, jnp.float32), cfg.depth_max)
        near = (planar / cfg.depth_max).reshape(raster.shape)
        raster = jnp.minimum(raster, near)
        if cfg.range_noise_std > 0.0 or cfg.dropout_prob > 0.0:
            raster = sensors_lib._corrupt(raster * cfg.depth_max, cfg.depth_max, cfg,
                                          key) / cfg.depth_max
        return raster, overflow

    return ranges_with, camera_with


def build_multi_env(cfg: EnvConfig, *, classifier: Classifier | None = None,
                    encoder: Encoder | None = None, scene_key: jax.Array | None = None,
                    classifier_inputs: bool | None = None,
                    stages: Stages = DEFAULT_STAGES) -> MultiEnv:
    """The world of ``cfg.num_uavs`` UAVs (arguments as :func:`uavjax.env.build_env`).

    Raises:
      ConfigError: random scenes (one scene per world is shared by its UAVs), or UAVs
        that cannot be placed ``multi.separation`` apart (:func:`uavjax.fleet.check`).
    """
    if cfg.random_scene:
        raise ConfigError("random_scene: not with several UAVs per world (num_uavs > 1 "
                          "shares one scene per world)")
    mc = cfg.multi
    fleet.check(mc, cfg.num_uavs, cfg.scene.start_clear_radius, cfg.uav_radius)
    base = build_env(cfg, classifier=classifier, encoder=encoder, scene_key=scene_key,
                     classifier_inputs=classifier_inputs, stages=stages)
    m = cfg.num_uavs
    dyn = make_dynamics(cfg.dynamics)
    scene, grid = base.scene, base.grid
    sc, dc, rc, ac = cfg.sensors, cfg.dynamics, cfg.rewards, cfg.avoidance
    if classifier_inputs is None:
        classifier_inputs = ac.source == "classifier"
    layout = ObsLayout(depth=cfg.obs == "depth", encoder=encoder,
                       target_height=cfg.obs_target_height,
                       bearing=(ac.bearing_reading and classifier_inputs
                                and not cfg.obs_bearing_reading),
                       obs_bearing=cfg.obs_bearing_reading)
    use_flag = ac.source != "none"
    v_max = speed_limits(dc)
    radius = cfg.uav_radius
    uav_ids = jnp.arange(m)

    def observe(local, pos, heading, vel, target, init_distance, key, centers, valid):
        ranges, camera = stages.ranges, stages.camera
        if mc.mutual_sensing:
            ranges, camera = _with_spheres(ranges, camera, centers, valid, radius)
        return sense(scene, local, pos, heading, vel, target, init_distance, key, sc,
                     v_max, layout, ranges=ranges, camera=camera)

    def neighbours(pos, vel, others_pos, others_vel, others):
        return neighbour_features(pos, vel, others_pos, others_vel, others,
                                  mc.neighbours, mc.neighbour_range, v_max)

    def draw(key, others_pos, others_target, others, angle=None):
        """(start, target) of one UAV from its reset key, apart from the others."""
        k_target = jax.random.split(key, 4)[1]  # the single env's target key
        starts, targets = fleet.candidates(scene, k_target, mc, radius, stages.target,
                                           grid, angle)
        return fleet.place(starts, targets, others_pos, others_target, others,
                           mc.separation)

    def spawn(key, start, target, others_pos, others_vel, others) -> State:
        """A fresh episode of one UAV at ``start`` bound for ``target``."""
        _, _, k_sense, k_next = jax.random.split(key, 4)
        init_distance = jnp.linalg.norm(target - start)
        d = dyn.init(start, jnp.zeros(3))
        local = stages.local_scene(scene, start, sc, grid=grid)
        seen = observe(local, start, d.heading, jnp.zeros(3), target, init_distance,
                       k_sense, others_pos, others)
        history = jnp.broadcast_to(seen.history_features,
                                   (ac.history, base.history_size))
        says = avoidance_verdict(scene, start, target, history, ac, classifier)
        avoid = avoidance_update(no_avoidance(), says, start, d.heading, target,
                                 seen.readings[sensors_lib.HORIZONTAL], ac)
        sim = SimState(dyn=d, v_cmd=jnp.zeros(3), target=target,
                       init_distance=init_distance, steps=jnp.zeros((), jnp.int32),
                       flag=avoid.flag, sec_target=avoid.sec_target,
                       sec_exists=avoid.sec_exists, history=history,
                       episode_return=jnp.zeros(()), key=k_next, scene=None)
        obs = jnp.concatenate([with_flag(seen.features, avoid.flag, use_flag),
                               neighbours(start, jnp.zeros(3), others_pos, others_vel,
                                          others)])
        metrics = {**reset_metrics(), **{k: jnp.zeros(()) for k in MULTI_METRICS}}
        return State(sim=sim, obs=obs, reward=jnp.zeros(()), done=jnp.zeros((), bool),
                     truncated=jnp.zeros((), bool), metrics=metrics,
                     info={**step_info(sim, seen), "active": jnp.ones((), bool)})

    def reset(keys: jax.Array) -> State:
        """A fresh world: ``keys [M]`` (one per UAV) → ``State [M]``.

        UAVs are placed one after the other, each apart from those placed before it;
        in the swap task UAV i takes its place ``2πi/M`` round the circle (a rotation
        drawn from the first UAV's key).
        """
        turn = jax.random.uniform(jax.random.fold_in(keys[0], fleet.CANDIDATES + 2),
                                  maxval=2 * jnp.pi)

        def place_one(carry, i):
            pos, tgt, placed = carry
            angle = turn + 2 * jnp.pi * i / m if mc.task == "swap" else None
            s, t = draw(keys[i], pos, tgt, placed, angle)
            return (pos.at[i].set(s), tgt.at[i].set(t), placed.at[i].set(True)), None

        init = (jnp.zeros((m, 3)), jnp.zeros((m, 3)), jnp.zeros(m, bool))
        (pos, tgt, _), _ = jax.lax.scan(place_one, init, uav_ids)
        vel = jnp.zeros((m, 3))
        return jax.vmap(lambda k, s, t, i: spawn(k, s, t, pos, vel, uav_ids != i))(
            keys, pos, tgt, uav_ids)

    def place(world: State, i: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(start, target) of UAV ``i``'s next episode (from its key), apart from the
        other active UAVs of ``world [M]`` where they are and where they go."""
        others = world.info["active"] & (uav_ids != i)
        return draw(world.sim.key[i], world.info["position"], world.sim.target, others)

    def spawn_at(world: State, i: jax.Array, start: jax.Array, target: jax.Array
                 ) -> State:
        """UAV ``i``'s fresh episode from ``start`` to ``target``, the other active UAVs
        of ``world [M]`` sensed where they are."""
        others = world.info["active"] & (uav_ids != i)
        return spawn(world.sim.key[i], start, target, world.info["position"],
                     world.info["velocity"], others)

    def respawn(world: State, i: jax.Array) -> State:
        """UAV ``i`` of ``world [M]`` restarts alone, placed against the others."""
        return spawn_at(world, i, *place(world, i))

    def step(state: State, action: jax.Array) -> State:
        """One control step of every UAV: ``action [M, 3]``; inactive UAVs stay put."""
        sim = state.sim
        active = state.info["active"]
        keys = jax.vmap(jax.random.split)(sim.key)
        v_cmd, nonfinite = jax.vmap(stages.command, (0, 0, None))(sim.v_cmd, action, dc)
        d = jax.vmap(dyn.step)(sim.dyn, v_cmd)
        d = jax.tree.map(lambda a, b: jnp.where(_rows(active, a), a, b), d, sim.dyn)
        p0, p1 = jax.vmap(position)(sim.dyn), jax.vmap(position)(d)
        vel = jax.vmap(velocity)(d)
        if mc.mutual_collision:
            uav_hit = jnp.any(spheres.swept_pair_contact(p0, p1, radius, active).hit, 1)
        else:
            uav_hit = jnp.zeros(m, bool)

        def one(i, sim_i, d_i, v_cmd_i, p0_i, p1_i, uav_hit_i, key_i, nonfinite_i):
            k_sense, k_next = key_i
            local = stages.local_scene(scene, p1_i, sc, grid=grid,
                                       reach=jnp.linalg.norm(p1_i - p0_i) + radius)
            hit = stages.collide(local, p0_i, p1_i, radius, broad_phase=sc.broad_phase)
            events = Events(
                arrived=arrived_along(p0_i, p1_i, sim_i.target, cfg.arrival_radius),
                collided=hit.hit | uav_hit_i, out_of_range=out_of_range(scene, p1_i))
            others = active & (uav_ids != i)
            seen = observe(local, p1_i, d_i.heading, velocity(d_i), sim_i.target,
                           sim_i.init_distance, k_sense, p1, others)
            history = jnp.concatenate([sim_i.history[1:], seen.history_features[None]])
            says = avoidance_verdict(scene, p1_i, sim_i.target, history, ac, classifier)
            avoid = avoidance_update(
                Avoidance(sim_i.flag, sim_i.sec_target, sim_i.sec_exists), says, p1_i,
                d_i.heading, sim_i.target, seen.readings[sensors_lib.HORIZONTAL], ac)
            reward, terms = step_rewards(p0_i, p1_i, d_i.heading, sim_i.target,
                                         seen.navigation, avoid, events, rc)
            end = termination(events, sim_i.steps + 1, cfg.max_steps)
            new_sim = sim_i.replace(
                dyn=d_i, v_cmd=v_cmd_i, steps=sim_i.steps + 1, flag=avoid.flag,
                sec_target=avoid.sec_target, sec_exists=avoid.sec_exists,
                history=history, episode_return=sim_i.episode_return + reward,
                key=k_next)
            metrics = step_metrics(terms, events, end.truncated, avoid.flag, nonfinite_i,
                                   seen.overflow | hit.overflow)
            metrics["uav_collided"] = uav_hit_i.astype(jnp.float32)
            metrics["scene_collided"] = hit.hit.astype(jnp.float32)
            obs = jnp.concatenate([with_flag(seen.features, avoid.flag, use_flag),
                                   neighbours(p1_i, velocity(d_i), p1, vel, others)])
            ends = end.done | end.truncated
            return State(sim=new_sim, obs=obs, reward=reward, done=end.done,
                         truncated=end.truncated, metrics=metrics,
                         info={**step_info(new_sim, seen), "active": ~ends})

        new = jax.vmap(one)(uav_ids, sim, d, v_cmd, p0, p1, uav_hit, keys, nonfinite)
        return jax.tree.map(lambda a, b: jnp.where(_rows(active, a), a, b), new, state)

    obs_size = base.obs_size + NEIGHBOUR_SIZE * mc.neighbours
    return MultiEnv(config=cfg, base=base, num_uavs=m, obs_size=obs_size,
                    feature_size=base.feature_size, history_size=base.history_size,
                    action_size=base.action_size, reset=reset, step=step,
                    respawn=respawn, place=place, spawn=spawn_at, scene=scene,
                    grid=grid)


def _rows(mask: jax.Array, like: jax.Array) -> jax.Array:
    """``mask [M]`` broadcast against ``like [M, ...]``."""
    return mask.reshape(mask.shape + (1,) * (like.ndim - mask.ndim))


class MultiBatchEnv(NamedTuple):
    """``num_worlds`` worlds of ``num_uavs`` UAVs as ``num_envs = W·M`` rows (world
    major), with the functions of :class:`uavjax.wrappers.BatchEnv`."""

    env: MultiEnv
    num_envs: int
    reset: Callable[[jax.Array], State]
    step: Callable[[State, jax.Array], State]
    num_worlds: int
    num_uavs: int


def batch_multi_env(menv: MultiEnv, num_worlds: int, *, auto_reset: bool = True,
                    reset_slots: int | None = None) -> MultiBatchEnv:
    """Vectorises ``menv`` over ``num_worlds`` worlds; finished UAVs restart alone.

    ``reset(key) -> State [W·M]``, ``step(State [W·M], action [W·M, 3]) -> State [W·M]``,
    as :func:`uavjax.wrappers.batch_env`: the step's reward, done, metrics and the
    finished episode's ``episode_return``, ``steps`` and ``init_distance`` are those of
    its last step, ``info["final_obs"]`` its last observation. The restarts run in two
    ``lax.while_loop`` loops of passes; each pass takes up to ``reset_slots`` worlds with a
    finished UAV still to do (default ``reset_slots_for(W)``) and one such UAV in each.
    The first loop places them (``MultiEnv.place``), each against the others as they
    then are (so two UAVs of a world finishing together are placed apart from each other
    too); the second starts their episodes (``MultiEnv.spawn``), so that each restarted
    UAV observes every other one at its final place, those restarting with it at their
    new starts. No pass runs on steps where no UAV finished.
    """
    if num_worlds < 1:
        raise ValueError(f"num_worlds must be >= 1, got {num_worlds}")
    w, m = num_worlds, menv.num_uavs
    slots = reset_slots_for(w) if reset_slots is None else int(reset_slots)
    if not 1 <= slots <= w:
        raise ValueError(f"reset_slots must be in [1, num_worlds={w}], got {slots}")
    v_reset, v_step = jax.vmap(menv.reset), jax.vmap(menv.step)
    v_place, v_spawn = jax.vmap(menv.place), jax.vmap(menv.spawn)

    def worlds(x):  # [W·M, ...] -> [W, M, ...]
        return x.reshape((w, m) + x.shape[1:])

    def rows(x):  # [W, M, ...] -> [W·M, ...]
        return x.reshape((w * m,) + x.shape[2:])

    def reset(key: jax.Array) -> State:
        """Independent first episodes of all worlds: ``State [W·M]``."""
        keys = jax.random.split(key, w * m)
        state = jax.tree.map(rows, v_reset(keys.reshape(w, m)))
        return state.replace(info={**state.info, "final_obs": state.obs})

    def pick(pending):
        """Up to ``slots`` worlds with a pending UAV (``widx``, the fill index ``w``
        for none), the same clipped to a world (``safe``), the first pending UAV of
        each (``uidx``), and ``put(x, y)``: ``x[widx, uidx] <- y``, fills dropped."""
        (widx,) = jnp.nonzero(jnp.any(pending, 1), size=slots, fill_value=w)
        safe = jnp.minimum(widx, w - 1)
        uidx = jnp.argmax(pending[safe], axis=1)

        def put(x, y):
            return x.at[widx, uidx].set(y, mode="drop")

        return safe, uidx, put, pending.at[widx, uidx].set(False, mode="drop")

    def place_pass(carry):
        s, pending = carry  # [W, M, ...], [W, M]
        safe, uidx, put, rest = pick(pending)
        start, target = v_place(jax.tree.map(lambda x: x[safe], s), uidx)
        # The placed UAV stands at its start, at rest, bound for its target.
        info = {**s.info, "position": put(s.info["position"], start),
                "velocity": put(s.info["velocity"], jnp.zeros_like(start)),
                "target": put(s.info["target"], target),
                "active": put(s.info["active"], jnp.ones_like(uidx, bool))}
        return s.replace(sim=s.sim.replace(target=put(s.sim.target, target)),
                         info=info), rest

    def spawn_pass(carry):
        s, pending = carry
        safe, uidx, put, rest = pick(pending)
        ws = jax.tree.map(lambda x: x[safe], s)
        slot = jnp.arange(slots)
        fresh = v_spawn(ws, uidx, ws.info["position"][slot, uidx],
                        ws.sim.target[slot, uidx])
        return write_fresh(s, fresh, put), rest

    def restart(s, finished):
        """``s [W, M]`` with every ``finished [W, M]`` UAV placed, then started."""
        def more(c):
            return jnp.any(c[1])

        s, _ = jax.lax.while_loop(more, place_pass, (s, finished))
        s, _ = jax.lax.while_loop(more, spawn_pass, (s, finished))
        return s

    def step(state: State, action: jax.Array) -> State:
        """Steps every UAV with ``action [W·M, 3]``; finished UAVs restart alone."""
        info = {k: v for k, v in state.info.items() if k != "final_obs"}
        s = jax.tree.map(worlds, state.replace(info=info))
        stepped = v_step(s, worlds(action))
        final_obs = rows(stepped.obs)
        if auto_reset:
            stepped = restart(stepped, stepped.done | stepped.truncated)
        stepped = jax.tree.map(rows, stepped)
        return stepped.replace(info={**stepped.info, "final_obs": final_obs})

    return MultiBatchEnv(env=menv, num_envs=w * m, reset=reset, step=step,
                         num_worlds=w, num_uavs=m)


def worlds_for(rows: int, num_uavs: int) -> int:
    """Worlds that hold at least ``rows`` UAVs: ``ceil(rows / M)``."""
    return -(-rows // num_uavs)


def batch_any(env: Env | MultiEnv, num_envs: int, *, auto_reset: bool = True
              ) -> BatchEnv | MultiBatchEnv:
    """``batch_env`` of a single-UAV env, or :func:`batch_multi_env` of a
    :class:`MultiEnv` over ``num_envs`` worlds (``num_envs · M`` rows)."""
    if isinstance(env, MultiEnv):
        return batch_multi_env(env, num_envs, auto_reset=auto_reset)
    return batch_env(env, num_envs, auto_reset=auto_reset)


def make_multi_rollout(menv: MultiEnv, act, trials: int = 100):
    """:func:`uavjax.evaluation.make_rollout` for several UAVs per world.

    Flies ``ceil(trials / M)`` worlds without auto-reset, so ``W·M >= trials`` UAV
    trials (world major), each UAV one episode; a UAV that has finished is frozen and
    out of the others' way. Returns the arrays of ``make_rollout`` over the ``W·M``
    trials, then ``uav_collision [W·M]`` bool: the trial ended in a collision with
    another UAV.
    """
    w = worlds_for(trials, menv.num_uavs)
    benv = batch_multi_env(menv, w, auto_reset=False)
    n, steps = benv.num_envs, menv.config.max_steps

    @jax.jit
    def run(actor_params, key):
        s0 = benv.reset(key)

        def body(carry, _):
            state, alive, outcome, count, ret, uav = carry
            action = jax.vmap(act, (None, 0))(actor_params, state.obs)
            nxt = benv.step(state, action)
            mt = nxt.metrics
            code = jnp.select([mt["arrived"] > 0, mt["collided"] > 0,
                               mt["out_of_range"] > 0, nxt.truncated], [0, 1, 2, 3], -1)
            ends = alive & (nxt.done | nxt.truncated)
            outcome = jnp.where(ends, code, outcome)
            uav = jnp.where(ends, mt["uav_collided"] > 0, uav)
            count = count + alive
            ret = ret + jnp.where(alive, nxt.reward, 0.0)
            # the env froze the finished UAVs: their positions stay put
            return (nxt, alive & ~ends, outcome, count, ret, uav), nxt.info["position"]

        init = (s0, jnp.ones(n, bool), jnp.full(n, 3), jnp.zeros(n, jnp.int32),
                jnp.zeros(n), jnp.zeros(n, bool))
        (_, _, outcome, count, ret, uav), pos = jax.lax.scan(body, init, None,
                                                              length=steps)
        pos = jnp.concatenate([s0.info["position"][None], pos])
        return (pos, outcome, count, s0.info["init_distance"], s0.info["target"], ret,
                uav)

    return run
