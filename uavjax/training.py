"""The training loop: N envs step together in jitted chunks, a short Python loop outside.

One *iteration* (inside ``lax.scan``): act with exploration noise (uniform random actions
during warm-up) → step all envs with auto-reset → store the N transitions → run U
gradient updates (once warm-up is over). A *chunk* is ``chunk_iters`` iterations in one
jitted call; between chunks Python logs, checkpoints and decides whether to stop.

``RunConfig`` = ``train`` (this module) + ``agent`` (uavjax.agents) + ``env``
(uavjax.env), each validated once; ``run_config`` builds it from presets, a YAML file and
dotted overrides such as ``train.updates_per_iter=4`` or ``agent.batch_size=128``.

Depth mode with ``encoder.end_to_end: true`` (beyond the paper): the env gives the raw
raster, the buffer stores it as uint8 (:func:`uavjax.encoder.depth_obs_codec`) beside
the rest of the observation, and the agent's CNN torso, seeded with the pre-trained
encoder, is trained by the critic (:func:`run_agent`, :mod:`uavjax.agents`); its
params live in the agent state, so checkpoints and ``--resume`` carry them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from uavjax import config as config_lib
from uavjax import sharding
from uavjax.agents import ALGOS, AgentConfig, AgentState, agent_config, make_agent
from uavjax.buffer import NStepRow, ReplayState, Transition, replay_add, replay_init
from uavjax.classifier import (
    classifier_for_run,
    classifier_info,
    parse_avoidance,
    reads_bearing,
)
from uavjax.config import ConfigError, bounded
from uavjax.encoder import (
    EncoderConfig,
    depth_obs_codec,
    encoder_config,
    encoder_for_env,
    end_to_end_torso,
    resolve_encoder,
)
from uavjax.env import Env, EnvConfig, State, build_env, env_config
from uavjax.multi import MultiEnv, batch_any, build_multi_env


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The training loop's settings (``configs/train.yaml``)."""

    num_envs: int = bounded(64, 1, doc="envs stepped together")
    total_episodes: int = bounded(1500, 1, doc="stop after this many finished episodes")
    seed: int = bounded(0, 0)
    updates_per_iter: int = bounded(16, 0, doc="gradient updates per iteration (U)")
    warmup_steps: int = bounded(5000, 0, doc="random-action transitions before updates")
    buffer_capacity: int = bounded(200_000, 1, doc="replay buffer rows")
    chunk_iters: int = bounded(50, 1, doc="iterations per jitted chunk")
    checkpoint_every: int = bounded(10, 1, doc="checkpoint every this many chunks")
    ma_alpha: float = bounded(0.05, 0.0, 1.0, lo_open=True,
                              doc="ma-reward ← (1−α)·ma + α·episode return")
    eval_trials: int = bounded(100, 1, doc="evaluation trials at the end")
    eval_seed: int = bounded(12345, 0, doc="fixed seed of the evaluation targets")
    select_every: int = bounded(
        10, 0, doc="validate the deterministic policy every this many chunks and at the "
        "end, and evaluate the best one (0: evaluate the last policy)")
    select_seed: int = bounded(
        54321, 0, doc="seed of the validation targets (must differ from eval_seed)")
    select_from: int = bounded(
        0, 0, doc="validate only once this many env steps are collected (0: from the "
        "start); the last policy is validated in any case")
    select_trials: int = bounded(
        0, 0, doc="trials of each validation (0: eval_trials), a multiple k of "
        "eval_trials: k sets of eval_trials trials, seeds select_seed … select_seed + "
        "k − 1; more trials, a selection less flattered by the luck of one validation")
    select_target: bool = bounded(
        True, doc="validate the target (Polyak-averaged) actor too, as a candidate of "
        "its own")
    max_env_steps: int = bounded(0, 0, doc="also stop after this many env steps (0: off)")
    devices: int | str = bounded(
        "all", doc="devices the envs, buffer and batch are sharded over: all or a count")

    def __post_init__(self):
        if self.select_every and self.select_seed == self.eval_seed:
            raise ConfigError(f"select_seed: must differ from eval_seed ({self.eval_seed}):"
                              " the policy is chosen on validation trials, not on the "
                              "evaluation's own")
        sets = (self.select_trials or self.eval_trials) // self.eval_trials
        if self.select_trials % self.eval_trials:
            raise ConfigError(f"select_trials: {self.select_trials} is not a multiple "
                              f"of eval_trials ({self.eval_trials})")
        if self.select_every and self.select_seed < self.eval_seed < (
                self.select_seed + sets):
            raise ConfigError(f"select_seed: the validation sets' seeds {self.select_seed}"
                              f"…{self.select_seed + sets - 1} must not include eval_seed "
                              f"({self.eval_seed})")
        if self.devices != "all" and not (
                isinstance(self.devices, int) and self.devices >= 1):
            raise ConfigError(f"devices: expected all or a count >= 1, got "
                              f"{self.devices!r}")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything one training run is made of; saved as ``config.yaml`` in the run dir."""

    train: TrainConfig = dataclasses.field(default_factory=TrainConfig)
    agent: AgentConfig = dataclasses.field(default_factory=AgentConfig)
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    scene: str = "urban"
    avoidance: str = "none"
    encoder: EncoderConfig = dataclasses.field(default_factory=EncoderConfig)


#: Sections of a run config file and of dotted overrides.
SECTIONS = ("train", "agent", "env", "encoder")


def run_config(*, scene: str = "urban", algo: str = "td3", obs: str | None = None,
               avoidance: str = "none", config: str | Path | None = None,
               overrides: Sequence[str] = (), **train_fields: Any) -> RunConfig:
    """Builds a validated :class:`RunConfig` from presets, a YAML and dotted overrides.

    Layers, later winning: ``configs/train.yaml``, ``configs/<algo>.yaml``,
    ``configs/env.yaml`` + the scene preset, the ``config`` file (sections ``train``,
    ``agent``, ``env``), ``train_fields`` (e.g. ``num_envs=64``), then ``overrides``
    (``section.key=value``; ``td3.`` / ``ddpg.`` are accepted for ``agent.``).
    """
    data: dict[str, Any] = {
        "train": config_lib.load_yaml(config_lib.CONFIG_DIR / "train.yaml"),
        "agent": config_lib.to_dict(agent_config(algo)) if algo in ALGOS
        else {"algo": algo},
        "env": {},
        "encoder": config_lib.to_dict(encoder_config()),
    }
    if config is not None:
        user = config_lib.load_yaml(config)
        unknown = sorted(set(user) - set(SECTIONS))
        if unknown:
            raise ConfigError(f"{unknown[0]}: unknown section in {config} "
                              f"(known: {', '.join(SECTIONS)})")
        data = config_lib.merge(data, user)
    data["train"] = config_lib.merge(data["train"], {k: v for k, v in train_fields.items()
                                                     if v is not None})
    fixed = []
    for text in overrides:
        keys, _ = config_lib.parse_override(text)
        head = keys[0]
        if head in ("td3", "ddpg"):
            text = "agent." + text.split(".", 1)[1]
        elif head not in SECTIONS:
            raise ConfigError(f"override {text!r}: the key must start with train., "
                              "agent., env. or encoder. (e.g. agent.batch_size=128)")
        fixed.append(text)
    data = config_lib.apply_overrides(data, fixed)
    if obs is not None:
        data["env"] = config_lib.merge(data["env"], {"obs": obs})
    if avoidance not in ("none", "expert") and not avoidance.startswith("classifier"):
        raise ConfigError(f"avoidance: {avoidance!r} is not one of none, expert, "
                          "classifier:PATH")
    source = "classifier" if avoidance.startswith("classifier") else avoidance
    section: dict[str, Any] = {"source": source}
    if source == "classifier":  # an absolute path, so resume and evaluate find it
        path = parse_avoidance(avoidance)
        avoidance = f"classifier:{path}"
        # The env keeps the feature vectors this classifier was trained on.
        section["bearing_reading"] = reads_bearing(classifier_info(path))
    data["env"] = config_lib.merge(data["env"], {"avoidance": section})
    try:
        env_cfg = env_config(scene, data["env"])
    except ConfigError as e:
        msg = str(e)
        if msg.split(":")[0].split(".")[0] in {f.name for f in dataclasses.fields(EnvConfig)}:
            msg = "env." + msg
        raise ConfigError(msg) from None
    train_cfg = config_lib.from_dict(TrainConfig, data["train"], prefix="train.")
    agent_cfg = config_lib.from_dict(AgentConfig, data["agent"], prefix="agent.")
    enc_cfg = config_lib.from_dict(EncoderConfig, data["encoder"], prefix="encoder.")
    if enc_cfg.end_to_end and env_cfg.obs != "depth":
        raise ConfigError("encoder.end_to_end: only with --obs depth (env.obs=depth)")
    if enc_cfg.end_to_end and source == "classifier":
        raise ConfigError("encoder.end_to_end: not with a classifier (it reads the "
                          "frozen encoder's features); use --avoidance none or expert")
    return RunConfig(train=train_cfg, agent=agent_cfg, env=env_cfg, scene=scene,
                     avoidance=avoidance, encoder=enc_cfg)


@struct.dataclass
class TrainState:
    """The loop's carry: all a checkpoint needs to continue bit-for-bit."""

    agent: AgentState
    replay: ReplayState
    env: State
    key: jax.Array
    env_steps: jax.Array  # [] int32, transitions collected
    iteration: jax.Array  # [] int32


class Trainer(NamedTuple):
    """Pure pieces of a training run; ``chunk`` is jitted."""

    config: RunConfig
    env: Env
    init: Any  # (key) -> TrainState
    chunk: Any  # (TrainState) -> (TrainState, stats: dict of [chunk_iters, ...])
    act: Any  # (actor_params, obs) -> action, deterministic
    obs_size: int
    num_devices: int = 1  # devices the chunk is sharded over (uavjax.sharding)
    shardings: Any = None  # TrainState of NamedSharding when num_devices > 1, else None


def run_env(cfg: RunConfig, *, classifier_inputs: bool | None = None
            ) -> Env | MultiEnv:
    """The env of a run's config, with what its config names on disk loaded: the
    frozen depth encoder (``encoder.path`` or the cache; end to end none, the env then
    gives the raster and the agent's torso encodes it) and, for -H runs
    (``avoidance: classifier:PATH``), the classifier, checked to read the feature
    vectors the env keeps. With ``env.num_uavs > 1`` the world of several UAVs
    (:func:`uavjax.multi.build_multi_env`; one shared policy flies them all, each
    UAV's transition a replay row). Loads files, never pre-trains
    (:func:`uavjax.pretraining.ensure_encoder` does). ``classifier_inputs``: see
    :func:`uavjax.env.build_env`.

    Raises:
      ConfigError: a missing encoder or classifier, or one that does not fit the env.
    """
    classifier = classifier_for_run(cfg)
    encoder = None if cfg.encoder.end_to_end else encoder_for_env(cfg.env, cfg.encoder)
    build = build_multi_env if cfg.env.num_uavs > 1 else build_env
    env = build(cfg.env, encoder=encoder, classifier=classifier,
                classifier_inputs=classifier_inputs)
    if classifier is not None:
        classifier.check_env(env)
    return env


def _obs_codec(cfg: RunConfig, env: Env):
    """End to end: the uint8 raster :class:`~uavjax.encoder.ObsCodec` of the buffer."""
    if not cfg.encoder.end_to_end:
        return None
    sc = cfg.env.sensors
    return depth_obs_codec(sc.depth_height, sc.depth_width, env.obs_size)


def run_agent(cfg: RunConfig, env: Env, **kwargs: Any):
    """The run's agent for ``env``: :func:`~uavjax.agents.make_agent`, and end to end
    (``encoder.end_to_end``) with the CNN torso seeded from the run's pre-trained
    encoder (found as the frozen mode finds it) and the buffer's ``unpack``.
    ``kwargs`` go to ``make_agent`` (``axis_name``, ``axis_size``)."""
    if not cfg.encoder.end_to_end:
        return make_agent(cfg.agent, env.obs_size, env.action_size, **kwargs)
    sc = cfg.env.sensors
    path = resolve_encoder(cfg.env, cfg.encoder)
    torso = end_to_end_torso(path, sc.depth_height, sc.depth_width)
    return make_agent(cfg.agent, env.obs_size, env.action_size, torso=torso,
                      unpack=_obs_codec(cfg, env).unpack, **kwargs)


def make_trainer(cfg: RunConfig, *, env: Env | None = None,
                 classifier_inputs: bool | None = None) -> Trainer:
    """Builds the env (:func:`run_env`, unless given), agent, buffer and the jitted
    chunk for ``cfg``. Nothing is pre-trained: a depth run's encoder must exist.

    With more than one device (``train.devices``, :mod:`uavjax.sharding`) the chunk is a
    ``shard_map`` over the mesh axis ``"envs"``: every device steps ``N / D`` envs, keeps
    ``capacity / D`` replay rows and ``1 / D`` of every batch, and the gradients are
    averaged across devices; ``init`` returns a state laid out as ``shardings`` says.

    Raises:
      ConfigError: when ``num_envs``, ``batch_size`` or ``buffer_capacity`` does not
        divide by the number of devices, or (``agent.n_step > 1``) the buffer holds
        fewer than ``n_step`` steps of all envs.
    """
    tc = cfg.train
    devices = sharding.resolve_devices(tc.devices)
    d = len(devices)
    sharding.check_divisible(tc.num_envs, cfg.agent.batch_size, tc.buffer_capacity, d)
    nstep = cfg.agent.n_step > 1  # rows then record where episodes ended (NStepRow)
    rows = tc.num_envs * cfg.env.num_uavs  # replay rows a step adds
    if nstep and tc.buffer_capacity < cfg.agent.n_step * rows:
        raise ConfigError(f"train.buffer_capacity: {tc.buffer_capacity} holds fewer than "
                          f"agent.n_step ({cfg.agent.n_step}) steps of {rows} rows")
    if env is None:
        env = run_env(cfg, classifier_inputs=classifier_inputs)
    # num_envs worlds; with several UAVs a world holds num_uavs rows (uavjax.multi)
    benv = batch_any(env, tc.num_envs)
    n, a_dim = benv.num_envs, env.action_size
    agent = run_agent(cfg, env, rows_per_step=n)
    codec = _obs_codec(cfg, env)
    # End to end the buffer keeps rasters as uint8 (ObsCodec); else obs as they are.
    store = (lambda x: x) if codec is None else codec.pack
    if d == 1:
        local_benv, local_agent = benv, agent

        def part(x):  # this device's envs of a [N, ...] array: all of them
            return x

        def mean(x):  # mean over devices of a per-device mean
            return x

        def total(x):  # sum over devices
            return x
    else:
        local_benv = batch_any(env, tc.num_envs // d)
        local_agent = run_agent(cfg, env, axis_name=sharding.AXIS, axis_size=d,
                                rows_per_step=n // d)

        def part(x):
            return sharding.local_part(x, n // d)

        def mean(x):
            return jax.lax.pmean(x, sharding.AXIS)

        def total(x):
            return jax.lax.psum(x, sharding.AXIS)

    def init(key: jax.Array) -> TrainState:
        k_agent, k_env, k_loop = jax.random.split(key, 3)
        env_state = benv.reset(k_env)
        zero_obs = store(jnp.zeros(env.obs_size))
        example = Transition(obs=zero_obs, action=jnp.zeros(a_dim),
                             reward=jnp.zeros(()), next_obs=zero_obs,
                             done=jnp.zeros(()))
        if nstep:
            example = NStepRow(example, jnp.zeros(()))
        return TrainState(agent=agent.init(k_agent),
                          replay=replay_init(tc.buffer_capacity, example),
                          env=env_state, key=k_loop, env_steps=jnp.zeros((), jnp.int32),
                          iteration=jnp.zeros((), jnp.int32))

    def iteration(ts: TrainState, _):
        key, k_act, k_rand, k_upd = jax.random.split(ts.key, 4)
        obs = ts.env.obs
        # Drawn for all N envs (the same on every device); each device keeps its own.
        explore = jax.vmap(local_agent.explore, (None, 0, 0))(
            ts.agent.actor_params, obs, part(jax.random.split(k_act, n)))
        random = part(jax.random.uniform(k_rand, (n, a_dim), minval=-1.0, maxval=1.0))
        warm = ts.env_steps < tc.warmup_steps
        action = jnp.where(warm, random, explore)
        nxt = local_benv.step(ts.env, action)
        trans = Transition(obs=store(obs), action=action, reward=nxt.reward,
                           next_obs=store(nxt.info["final_obs"]),
                           done=nxt.done.astype(jnp.float32))
        if nstep:
            trans = NStepRow(trans, (nxt.done | nxt.truncated).astype(jnp.float32))
        replay = replay_add(ts.replay, trans)
        env_steps = ts.env_steps + n
        learn = (env_steps >= tc.warmup_steps) & (tc.updates_per_iter > 0)

        def do_update(agent_state):
            return local_agent.update_many(agent_state, replay, k_upd,
                                           tc.updates_per_iter)

        def skip(agent_state):
            _, m = jax.eval_shape(do_update, agent_state)
            return agent_state, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), m)

        if tc.updates_per_iter > 0:
            agent_state, losses = jax.lax.cond(learn, do_update, skip, ts.agent)
        else:
            agent_state, losses = ts.agent, {}
        finished = nxt.done | nxt.truncated
        m = nxt.metrics
        out = {
            "finished": finished,  # [N]
            "episode_return": nxt.info["episode_return"],  # [N], valid where finished
            "episode_steps": nxt.info["steps"],
            "arrived": m["arrived"] > 0,
            "collided": m["collided"] > 0,
            "out_of_range": m["out_of_range"] > 0,
            "timeout": nxt.truncated,
            **({"uav_collided": m["uav_collided"] > 0}  # several UAVs: with another one
               if "uav_collided" in m else {}),
            "learning": learn,
            "losses": losses,
            "reward_terms": {k: mean(jnp.mean(v)) for k, v in m.items()
                             if k.startswith("reward/")},
            "avoiding": mean(jnp.mean(m["avoiding"])),
            "nonfinite_action": total(jnp.sum(m["nonfinite_action"])),
            "broadphase_overflow": total(jnp.sum(m["broadphase_overflow"])),
        }
        ts = ts.replace(agent=agent_state, replay=replay, env=nxt, key=key,
                        env_steps=env_steps, iteration=ts.iteration + 1)
        return ts, out

    if d == 1:
        @jax.jit
        def chunk(ts: TrainState):
            return jax.lax.scan(iteration, ts, None, length=tc.chunk_iters)

        return Trainer(config=cfg, env=env, init=init, chunk=chunk, act=agent.act,
                       obs_size=env.obs_size)

    mesh = sharding.make_mesh(devices)
    specs = train_state_specs(jax.eval_shape(init, jax.random.key(0)))
    per_env = sharding.P(None, sharding.AXIS)  # [chunk_iters, N]
    out_specs = {k: per_env for k in ("finished", "episode_return", "episode_steps",
                                      "arrived", "collided", "out_of_range", "timeout")}
    if cfg.env.num_uavs > 1:
        out_specs["uav_collided"] = per_env
    out_specs.update(dict.fromkeys(("learning", "losses", "reward_terms", "avoiding",
                                    "nonfinite_action", "broadphase_overflow"),
                                   sharding.P()))
    local_capacity = tc.buffer_capacity // d

    def local_chunk(ts: TrainState):
        # Inside shard_map each device sees its own capacity / D rows of the buffer.
        ts = ts.replace(replay=ts.replay.replace(capacity=local_capacity))
        ts, out = jax.lax.scan(iteration, ts, None, length=tc.chunk_iters)
        return ts.replace(replay=ts.replay.replace(capacity=tc.buffer_capacity)), out

    shardings = sharding.named_shardings(mesh, specs)
    chunk = jax.jit(sharding.shard_map(local_chunk, mesh, (specs,), (specs, out_specs)))
    return Trainer(config=cfg, env=env, init=jax.jit(init, out_shardings=shardings),
                   chunk=chunk, act=agent.act, obs_size=env.obs_size, num_devices=d,
                   shardings=shardings)


def train_state_specs(ts: TrainState) -> TrainState:
    """The ``PartitionSpec`` of every leaf of a sharded :class:`TrainState`.

    The env batch and the replay rows are split on their leading axis over the mesh axis
    ``"envs"``; the agent, the buffer's cursors (the same on every device, each device
    adding N / D rows per iteration), the loop key and the counters are replicated.
    """
    return TrainState(
        agent=sharding.replicated_specs(ts.agent),
        replay=ts.replay.replace(data=sharding.leading_specs(ts.replay.data),
                                 insert=sharding.P(), size=sharding.P()),
        env=sharding.leading_specs(ts.env), key=sharding.P(), env_steps=sharding.P(),
        iteration=sharding.P())


def config_to_yaml_dict(cfg: RunConfig) -> dict[str, Any]:
    """Plain-data form of a RunConfig (for ``config.yaml`` in the run dir)."""
    return config_lib.to_dict(cfg)


def run_config_from_dict(data: Mapping[str, Any]) -> RunConfig:
    """Inverse of :func:`config_to_yaml_dict` (validated).

    A -H run saved before ``env.avoidance.bearing_reading`` existed keeps the feature
    vectors its classifier was trained on: without the bearing range.
    """
    avoid = data.get("env", {}).get("avoidance", {})
    if (str(data.get("avoidance", "")).startswith("classifier")
            and isinstance(avoid, Mapping) and "bearing_reading" not in avoid):
        data = config_lib.merge(dict(data), {"env": {"avoidance": {
            "bearing_reading": False}}})
    return config_lib.from_dict(RunConfig, data)
