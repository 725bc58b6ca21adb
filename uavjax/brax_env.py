"""The UAV env behind brax's ``Env`` interface, so brax's own PPO and SAC can train it.

brax is an optional extra (``pip install 'uavjax[brax]'``); nothing else in uavjax
imports it. Importing this module puts back ``jax.device_put_replicated`` and
``jax.device_put_sharded`` where jax no longer has them (removed in jax 0.10; brax 0.14's
trainers still call them).

    from brax.training.agents.ppo import train as ppo
    from uavjax.brax_env import BraxUavEnv, wrap_for_training

    env = BraxUavEnv("urban")                       # one UAV, brax's interface
    make_policy, params, metrics = ppo.train(
        env, num_timesteps=1_000_000, num_envs=256, episode_length=env.episode_length,
        wrap_env_fn=wrap_for_training)              # fresh targets at every reset

:class:`BraxUavEnv` maps our :class:`uavjax.env.State` onto brax's ``State``:
``pipeline_state`` is the whole uavjax state, ``obs`` / ``reward`` / ``metrics`` are ours
(every reward term as ``reward/<term>``), and ``done`` (a float, as brax wants) is 1 in a
terminal state (arrival, collision, out of range). The time-out is brax's: its
``EpisodeWrapper`` ends an episode after ``episode_length`` steps and marks it in
``info["truncation"]``, which PPO and SAC bootstrap — so pass ``env.episode_length``
(our ``max_steps``; :func:`wrap_for_training` caps it there). Were our time-out also
``done``, brax would count it as terminal.

brax's default training wrapper (``brax.envs.training.wrap``) auto-resets an env to the
state it *first* started from, so every env would fly to the same target for the whole
run. :func:`wrap_for_training` is brax's wrapper with that one piece replaced: a finished
env starts a new episode (new target, new scene when the config draws one) from its own
PRNG key, as :func:`uavjax.wrappers.batch_env` does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

try:
    from brax.envs import base as brax_base
    from brax.envs.wrappers import training as brax_training
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("uavjax.brax_env needs brax: pip install 'uavjax[brax]'") from e

from uavjax.env import Env, make_env


def _stacked_on(devices: Sequence[jax.Device]) -> NamedSharding:
    return NamedSharding(Mesh(np.asarray(list(devices)), ("devices",)),
                         PartitionSpec("devices"))


def _device_put_replicated(x: Any, devices: Sequence[jax.Device]) -> Any:
    """``x`` stacked once per device, entry ``i`` on ``devices[i]`` (as jax had it)."""
    sharding = _stacked_on(devices)
    return jax.tree.map(lambda a: jax.device_put(jnp.stack([a] * len(devices)),
                                                 sharding), x)


def _device_put_sharded(shards: Sequence[Any], devices: Sequence[jax.Device]) -> Any:
    """``shards[i]`` on ``devices[i]``, stacked on a new leading axis (as jax had it)."""
    sharding = _stacked_on(devices)
    return jax.tree.map(lambda *xs: jax.device_put(jnp.stack(xs), sharding), *shards)


# brax 0.14's PPO and SAC call jax.device_put_replicated, which jax removed in 0.10:
# put back the two removed helpers, with the sharding-based definitions of jax's pmap
# migration guide, only where they are missing (nothing existing is replaced).
for _name, _fn in (("device_put_replicated", _device_put_replicated),
                   ("device_put_sharded", _device_put_sharded)):
    try:
        getattr(jax, _name)
    except AttributeError:
        setattr(jax, _name, _fn)


class BraxUavEnv(brax_base.Env):
    """One UAV of a uavjax env, as a ``brax.envs.base.Env``.

    Args:
      env: a built :class:`uavjax.env.Env`; or None to build ``make_env(scene, obs,
        **make_env_kwargs)``.
      scene, obs, make_env_kwargs: passed to :func:`uavjax.env.make_env` when ``env``
        is None.
    """

    def __init__(self, scene: str = "urban", obs: str | None = None, *,
                 env: Env | None = None, **make_env_kwargs: Any):
        self.uav_env = env if env is not None else make_env(scene, obs=obs,
                                                            **make_env_kwargs)

    def reset(self, rng: jax.Array) -> brax_base.State:
        """A new episode from ``rng`` (a raw ``uint32 [2]`` key, as brax passes)."""
        s = self.uav_env.reset(rng)
        zero = jnp.zeros((), jnp.float32)
        return brax_base.State(pipeline_state=s, obs=s.obs,
                               reward=s.reward.astype(jnp.float32), done=zero,
                               metrics=dict(s.metrics), info={"truncation": zero})

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        """One control step for ``action [3]`` in ``[-1, 1]``."""
        s = self.uav_env.step(state.pipeline_state, action)
        info = {**state.info, "truncation": s.truncated.astype(jnp.float32)}
        return state.replace(pipeline_state=s, obs=s.obs,
                             reward=s.reward.astype(jnp.float32),
                             done=s.done.astype(jnp.float32),
                             metrics={**state.metrics, **s.metrics}, info=info)

    @property
    def observation_size(self) -> int:
        return self.uav_env.obs_size

    @property
    def action_size(self) -> int:
        return self.uav_env.action_size

    @property
    def backend(self) -> str:
        return "uavjax"

    @property
    def episode_length(self) -> int:
        """Steps before the time-out (``env.max_steps``): brax's ``episode_length``."""
        return self.uav_env.config.max_steps


class FreshAutoResetWrapper(brax_base.Wrapper):
    """brax's ``AutoResetWrapper``, except that a finished env starts a *new* episode.

    The new episode is drawn from the key the env carries for its next reset
    (``pipeline_state.sim.key``), so each episode has its own target. The resets run
    only on steps where some env finished (a ``lax.cond``).
    """

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        if "steps" in state.info:
            steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]),
                              state.info["steps"])
            state.info.update(steps=steps)
        state = state.replace(done=jnp.zeros_like(state.done))
        state = self.env.step(state, action)
        base = self.env.unwrapped

        def renew(state):
            # Batched (this wrapper sits above brax's VmapWrapper): one key per env.
            fresh = jax.vmap(base.reset)(state.pipeline_state.sim.key)
            done = state.done

            def where_done(new, old):
                d = jnp.reshape(done, done.shape + (1,) * (old.ndim - done.ndim))
                return jnp.where(d > 0, new, old)

            return state.replace(
                pipeline_state=jax.tree.map(where_done, fresh.pipeline_state,
                                            state.pipeline_state),
                obs=where_done(fresh.obs, state.obs))

        return jax.lax.cond(jnp.any(state.done > 0), renew, lambda s: s, state)


def wrap_for_training(env: brax_base.Env, episode_length: int = 1000,
                      action_repeat: int = 1,
                      randomization_fn: Callable | None = None) -> brax_base.Wrapper:
    """``brax.envs.training.wrap`` with fresh episodes on reset (pass as ``wrap_env_fn``).

    Vmap → episode bookkeeping → :class:`FreshAutoResetWrapper`, the order brax uses.
    ``episode_length`` is capped at the env's own time-out (``max_steps``).
    """
    if randomization_fn is not None:
        raise ValueError("randomization_fn: uavjax draws its scenes itself "
                         "(env.random_scene); brax's domain randomisation does not apply")
    limit = getattr(env.unwrapped, "episode_length", episode_length)
    env = brax_training.VmapWrapper(env)
    env = brax_training.EpisodeWrapper(env, min(episode_length, limit), action_repeat)
    return FreshAutoResetWrapper(env)
