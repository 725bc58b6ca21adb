"""The brax wrapper (uavjax.brax_env): brax's PPO and SAC train our env.

Skipped when brax (the optional extra ``uavjax[brax]``) is not installed; CI installs it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

from uavjax.brax_env import BraxUavEnv, wrap_for_training  # noqa: E402
from uavjax.env import make_env  # noqa: E402

MAX_STEPS = 4


@pytest.fixture(scope="module")
def env():
    return BraxUavEnv(env=make_env("urban", overrides={"max_steps": MAX_STEPS}))


@pytest.mark.slow
def test_wrapper_steps_like_the_env_and_resets_to_new_targets(env):
    """brax's interface over our env: the same obs and rewards as our own step, and
    after an episode ends a new target (brax's own wrapper would replay the first)."""
    assert (env.observation_size, env.action_size) == (20, 3)
    assert env.episode_length == MAX_STEPS
    n, steps = 4, MAX_STEPS + 1
    actions = jax.random.uniform(jax.random.key(1), (steps, n, 3), minval=-1.0,
                                 maxval=1.0)
    wrapped = wrap_for_training(env, episode_length=MAX_STEPS)

    def go(key):
        s = wrapped.reset(jax.random.split(key, n))
        first = s.pipeline_state.sim.target

        def body(s, a):
            s = wrapped.step(s, a)
            return s, (s.obs, s.reward, s.done, s.info["truncation"])
        s, out = jax.lax.scan(body, s, actions)
        return first, s.pipeline_state.sim.target, out

    first, after, (obs, reward, done, trunc) = jax.jit(go)(jax.random.PRNGKey(0))
    done, trunc = np.asarray(done), np.asarray(trunc)
    # Independent: our env, vmapped by hand, on the same keys and actions, until each
    # episode ends (the wrapper then shows the next episode's first observation).
    uav = env.uav_env
    step = jax.jit(jax.vmap(uav.step))
    s = jax.vmap(uav.reset)(jax.random.split(jax.random.PRNGKey(0), n))
    for t in range(MAX_STEPS):
        s = step(s, actions[t])
        alive = ~done[:t].any(axis=0)
        np.testing.assert_allclose(np.asarray(reward[t])[alive],
                                   np.asarray(s.reward)[alive], rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(done[t][alive],
                                      np.asarray(s.done | s.truncated)[alive])
        going = alive & (done[t] == 0)
        np.testing.assert_allclose(np.asarray(obs[t])[going], np.asarray(s.obs)[going],
                                   rtol=1e-5, atol=1e-6)
    assert done[:MAX_STEPS].any(axis=0).all()  # every env's first episode has ended
    assert trunc[MAX_STEPS - 1][done[:MAX_STEPS - 1].sum(axis=0) == 0].all()
    assert np.all(np.asarray(jnp.any(after != first, axis=-1)))  # new targets


@pytest.mark.slow
def test_brax_ppo_trains_a_few_iterations(env):
    import functools  # noqa: PLC0415

    from brax.training.agents.ppo import networks as ppo_networks  # noqa: PLC0415
    from brax.training.agents.ppo import train as ppo  # noqa: PLC0415

    progress = []
    make_policy, params, metrics = ppo.train(
        environment=env, num_timesteps=160, episode_length=env.episode_length,
        wrap_env_fn=wrap_for_training, num_envs=8, batch_size=8, num_minibatches=2,
        unroll_length=5, num_updates_per_batch=1, num_evals=2, num_eval_envs=4,
        network_factory=functools.partial(ppo_networks.make_ppo_networks,
                                          policy_hidden_layer_sizes=(16, 16),
                                          value_hidden_layer_sizes=(16, 16)),
        seed=0, progress_fn=lambda step, m: progress.append((step, dict(m))))
    assert progress[-1][0] >= 160
    assert np.isfinite(float(metrics["eval/episode_reward"]))
    # The trained policy acts on our observations.
    policy = make_policy(params, deterministic=True)
    action, _ = policy(jnp.zeros((1, env.observation_size)), jax.random.PRNGKey(0))
    assert action.shape == (1, 3) and np.all(np.abs(np.asarray(action)) <= 1.0)
