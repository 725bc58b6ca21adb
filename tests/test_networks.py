"""Tests of uavjax.networks: shapes, ranges, init scales, configurable widths."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.networks import FINAL_INIT_SCALE, Actor, CriticEnsemble


def _mlp_params(variables, critic=False):
    p = variables["params"]
    return p["critics"]["mlp"] if critic else p["mlp"]


@pytest.mark.parametrize("batch", [(), (3, 4)])
def test_actor_shapes_and_range(batch):
    actor = Actor(action_dim=3, hidden=(8, 6))
    params = jax.jit(actor.init)(jax.random.key(0), jnp.zeros((*batch, 7)))
    # Large random inputs and large weights saturate tanh: still inside [-1, 1].
    params = jax.tree.map(lambda x: 50.0 * x, params)
    obs = 100.0 * jax.random.normal(jax.random.key(1), (*batch, 7))
    out = jax.jit(actor.apply)(params, obs)
    assert out.shape == (*batch, 3)
    assert bool(jnp.all(jnp.abs(out) <= 1.0))


@pytest.mark.parametrize("num_critics", [1, 3])
def test_ensemble_shape_and_members_differ(num_critics):
    critic = CriticEnsemble(num_critics=num_critics, hidden=(8, 6, 5))
    obs, act = jnp.ones((10, 7)), jnp.ones((10, 3))
    params = jax.jit(critic.init)(jax.random.key(0), obs, act)
    q = jax.jit(critic.apply)(params, obs, act)
    assert q.shape == (num_critics, 10)
    assert jax.eval_shape(critic.apply, params, obs[0], act[0]).shape == (num_critics,)
    k0 = np.asarray(_mlp_params(params, True)["hidden_0"]["kernel"])
    assert k0.shape == (num_critics, 10, 8)
    for i in range(1, num_critics):  # independent init per member
        assert not np.allclose(k0[0], k0[i])


def test_ensemble_member_equals_single_critic_forward():
    """Member i of the ensemble is exactly concat → ReLU MLP → 1 with its own params."""
    critic = CriticEnsemble(num_critics=2, hidden=(6, 4))
    obs = jax.random.normal(jax.random.key(1), (9, 5))
    act = jax.random.uniform(jax.random.key(2), (9, 2), minval=-1, maxval=1)
    params = critic.init(jax.random.key(0), obs, act)
    p = jax.tree.map(np.asarray, _mlp_params(params, True))
    q = np.asarray(critic.apply(params, obs, act))
    for i in range(2):
        x = np.concatenate([np.asarray(obs), np.asarray(act)], -1)
        for name in ("hidden_0", "hidden_1"):
            x = np.maximum(x @ p[name]["kernel"][i] + p[name]["bias"][i], 0.0)
        ref = (x @ p["out"]["kernel"][i] + p["out"]["bias"][i])[:, 0]
        np.testing.assert_allclose(q[i], ref, rtol=1e-5, atol=1e-6)


def test_init_scales():
    """Hidden layers U(±1/sqrt(fan_in)) (kernel and bias), output layer U(±3e-3)."""
    actor = Actor(action_dim=4, hidden=(64, 32))
    p = _mlp_params(actor.init(jax.random.key(0), jnp.zeros((1, 100))))
    for name, fan_in in (("hidden_0", 100), ("hidden_1", 64)):
        bound = fan_in ** -0.5
        for leaf in ("kernel", "bias"):
            x = np.abs(np.asarray(p[name][leaf]))
            assert x.max() <= bound
            assert x.max() > 0.8 * bound  # actually spread over the range
    for leaf in ("kernel", "bias"):
        x = np.abs(np.asarray(p["out"][leaf]))
        assert x.max() <= FINAL_INIT_SCALE
        assert x.max() > 0.5 * FINAL_INIT_SCALE
    # Near-zero initial actions and Q values.
    out = actor.apply({"params": {"mlp": p}}, jax.random.normal(jax.random.key(1),
                                                                 (16, 100)))
    assert float(jnp.max(jnp.abs(out))) < 0.05
    critic = CriticEnsemble(2, (64, 32))
    cparams = critic.init(jax.random.key(2), jnp.zeros((1, 10)), jnp.zeros((1, 2)))
    pk = np.asarray(_mlp_params(cparams, True)["out"]["kernel"])
    assert np.abs(pk).max() <= FINAL_INIT_SCALE


def test_default_sizes_are_the_papers():
    actor = Actor(action_dim=3)
    p = _mlp_params(jax.eval_shape(actor.init, jax.random.key(0), jnp.zeros((1, 20))))
    assert [p[f"hidden_{i}"]["kernel"].shape for i in range(4)] == [
        (20, 256), (256, 256), (256, 256), (256, 256)]
    assert p["out"]["kernel"].shape == (256, 3)
    critic = CriticEnsemble(num_critics=2)
    c = _mlp_params(jax.eval_shape(critic.init, jax.random.key(0), jnp.zeros((1, 20)),
                                   jnp.zeros((1, 3))), True)
    assert [c[f"hidden_{i}"]["kernel"].shape for i in range(4)] == [
        (2, 23, 256), (2, 256, 256), (2, 256, 256), (2, 256, 128)]
    assert c["out"]["kernel"].shape == (2, 128, 1)


def test_hidden_sizes_configurable():
    actor = Actor(action_dim=2, hidden=(4, 3))
    p = _mlp_params(actor.init(jax.random.key(0), jnp.zeros((1, 5))))
    assert sorted(p) == ["hidden_0", "hidden_1", "out"]
    assert p["hidden_0"]["kernel"].shape == (5, 4)
    assert p["hidden_1"]["kernel"].shape == (4, 3)
    assert p["out"]["kernel"].shape == (3, 2)
