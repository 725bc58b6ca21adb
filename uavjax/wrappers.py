"""Batching and auto-reset around the single-UAV env: the one place where ``vmap`` goes.

``benv = batch_env(env, num_envs)``: ``benv.reset(key) -> State [N]``,
``benv.step(state, action [N, 3]) -> State [N]``. When an episode ends (done or
truncated), that env starts a new episode with a fresh target — and a fresh scene when the
config asks for one — drawn from the env's own PRNG key, never a replay of the first reset.

The reset runs only on steps where some env finished (a ``lax.cond`` on the batch, not a
per-env select that would pay for a reset every step). The step's ``reward``, ``done``,
``truncated`` and ``metrics`` are those of the finished episode's last step; its last
observation is kept in ``info["final_obs"]`` so a replay buffer stores the true next
observation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavjax.env import Env, State


class BatchEnv(NamedTuple):
    """``num_envs`` copies of an env with auto-reset; functions are pure and jittable."""

    env: Env
    num_envs: int
    reset: Callable[[jax.Array], State]
    step: Callable[[State, jax.Array], State]


def _select(mask: jax.Array, a, b):
    """Per-env ``where(mask, a, b)`` over matching pytrees with leading dim N."""

    def pick(x, y):
        m = mask.reshape(mask.shape + (1,) * (x.ndim - 1))
        return jnp.where(m, x, y)

    return jax.tree.map(pick, a, b)


def batch_env(env: Env, num_envs: int, *, auto_reset: bool = True) -> BatchEnv:
    """Vectorises ``env`` over ``num_envs`` UAVs, with auto-reset by default."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    v_reset = jax.vmap(env.reset)
    v_step = jax.vmap(env.step)

    def reset(key: jax.Array) -> State:
        """Independent first episodes for all envs: ``State [N]``."""
        state = v_reset(jax.random.split(key, num_envs))
        return state.replace(info={**state.info, "final_obs": state.obs})

    def step(state: State, action: jax.Array) -> State:
        """Steps all envs with ``action [N, 3]``; finished envs start new episodes."""
        info = {k: v for k, v in state.info.items() if k != "final_obs"}
        stepped = v_step(state.replace(info=info), action)
        final_obs = stepped.obs
        if not auto_reset:
            return stepped.replace(info={**stepped.info, "final_obs": final_obs})
        finished = stepped.done | stepped.truncated

        def do_reset(s: State) -> State:
            fresh = v_reset(s.sim.key)
            sim = _select(finished, fresh.sim, s.sim)
            obs = _select(finished, fresh.obs, s.obs)
            # Info describes the current (new) episode, except the record of the old one.
            new_info = _select(finished, fresh.info, s.info)
            new_info["episode_return"] = s.info["episode_return"]
            new_info["steps"] = s.info["steps"]
            new_info["init_distance"] = s.info["init_distance"]
            return s.replace(sim=sim, obs=obs, info=new_info)

        out = jax.lax.cond(jnp.any(finished), do_reset, lambda s: s, stepped)
        return out.replace(info={**out.info, "final_obs": final_obs})

    return BatchEnv(env=env, num_envs=num_envs, reset=reset, step=step)
