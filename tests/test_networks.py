"""Tests of uavjax.networks: shapes, ranges, forward pass vs NumPy, init scales, sizes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.networks import FINAL_INIT_SCALE, Actor, CriticEnsemble

OBS = 100  # large fan-in: the init bounds 1/sqrt(fan_in) are then distinct per layer


def _np_mlp(p, x):
    names = sorted(k for k in p if k.startswith("hidden_"))
    for name in names:
        x = np.maximum(x @ p[name]["kernel"] + p[name]["bias"], 0.0)
    return x @ p["out"]["kernel"] + p["out"]["bias"]


def _check_init(p, fan_ins):
    """Hidden kernel and bias U(±1/sqrt(fan_in)), output layer U(±3e-3)."""
    for i, fan_in in enumerate(fan_ins):
        bound = fan_in**-0.5
        for leaf in ("kernel", "bias"):
            x = np.abs(p[f"hidden_{i}"][leaf])
            assert x.max() <= bound
            if x.size >= 50:  # spread over the whole range (fails w.p. < 1e-4)
                assert x.max() > 0.8 * bound
    for leaf in ("kernel", "bias"):
        x = np.abs(p["out"][leaf])
        assert x.max() <= FINAL_INIT_SCALE
        if x.size >= 50:
            assert x.max() > 0.8 * FINAL_INIT_SCALE


def test_actor_init_forward_shapes_and_range():
    actor = Actor(action_dim=3, hidden=(64, 32))
    params = jax.jit(actor.init)(jax.random.key(0), jnp.zeros((1, OBS)))
    p = jax.tree.map(np.asarray, params["params"]["mlp"])
    _check_init(p, (OBS, 64))
    apply = jax.jit(actor.apply)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((16, OBS)).astype(np.float32)
    out = np.asarray(apply(params, obs))
    np.testing.assert_allclose(out, np.tanh(_np_mlp(p, obs)), atol=1e-6)
    assert np.abs(out).max() < 0.05  # small output layer: near-zero initial actions
    # Large weights and inputs saturate tanh: still within [-1, 1], for any batch dims.
    big = jax.tree.map(lambda x: 50.0 * np.asarray(x), params)
    for batch in [(), (5,), (3, 4)]:
        obs = 100.0 * rng.standard_normal((*batch, OBS)).astype(np.float32)
        out = np.asarray(apply(big, obs))
        assert out.shape == (*batch, 3)
        assert np.abs(out).max() <= 1.0
        assert np.abs(out).max() > 0.999


@pytest.mark.parametrize("num_critics", [1, 3])
def test_ensemble_init_forward_and_shape(num_critics):
    critic = CriticEnsemble(num_critics=num_critics, hidden=(16, 8, 5))
    obs_dim, act_dim = 7, 3
    params = jax.jit(critic.init)(
        jax.random.key(0), jnp.zeros((1, obs_dim)), jnp.zeros((1, act_dim))
    )
    p = jax.tree.map(np.asarray, params["params"]["critics"]["mlp"])
    assert p["hidden_0"]["kernel"].shape == (num_critics, obs_dim + act_dim, 16)
    assert p["out"]["kernel"].shape == (num_critics, 5, 1)
    rng = np.random.default_rng(1)
    obs = rng.standard_normal((9, obs_dim)).astype(np.float32)
    act = rng.uniform(-1, 1, (9, act_dim)).astype(np.float32)
    q = np.asarray(jax.jit(critic.apply)(params, obs, act))
    assert q.shape == (num_critics, 9)
    x = np.concatenate([obs, act], -1)
    for i in range(num_critics):
        member = jax.tree.map(lambda v, i=i: v[i], p)
        _check_init(member, (obs_dim + act_dim, 16, 8))
        np.testing.assert_allclose(q[i], _np_mlp(member, x)[:, 0], rtol=1e-5, atol=1e-7)
        if i:  # independent init per member
            assert not np.allclose(
                p["hidden_0"]["kernel"][0], member["hidden_0"]["kernel"]
            )
    single = jax.eval_shape(critic.apply, params, obs[0], act[0])
    assert single.shape == (num_critics,)
    assert jax.eval_shape(
        critic.apply, params, obs.reshape(3, 3, -1), act.reshape(3, 3, -1)
    ).shape == (num_critics, 3, 3)


def test_default_sizes_are_the_papers():
    actor = Actor(action_dim=3)
    p = jax.eval_shape(actor.init, jax.random.key(0), jnp.zeros((1, 20)))
    p = p["params"]["mlp"]
    assert [p[f"hidden_{i}"]["kernel"].shape for i in range(4)] == [
        (20, 256),
        (256, 256),
        (256, 256),
        (256, 256),
    ]
    assert p["out"]["kernel"].shape == (256, 3)
    critic = CriticEnsemble(num_critics=2)
    c = jax.eval_shape(
        critic.init, jax.random.key(0), jnp.zeros((1, 20)), jnp.zeros((1, 3))
    )
    c = c["params"]["critics"]["mlp"]
    assert [c[f"hidden_{i}"]["kernel"].shape for i in range(4)] == [
        (2, 23, 256),
        (2, 256, 256),
        (2, 256, 256),
        (2, 256, 128),
    ]
    assert c["out"]["kernel"].shape == (2, 128, 1)


def test_hidden_sizes_configurable():
    actor = Actor(action_dim=2, hidden=(4, 3))
    p = jax.eval_shape(actor.init, jax.random.key(0), jnp.zeros((1, 5)))
    p = p["params"]["mlp"]
    assert sorted(p) == ["hidden_0", "hidden_1", "out"]
    assert p["hidden_0"]["kernel"].shape == (5, 4)
    assert p["hidden_1"]["kernel"].shape == (4, 3)
    assert p["out"]["kernel"].shape == (3, 2)
    critic = CriticEnsemble(num_critics=4, hidden=(6,))
    c = jax.eval_shape(
        critic.init, jax.random.key(0), jnp.zeros((1, 5)), jnp.zeros((1, 2))
    )
    c = c["params"]["critics"]["mlp"]
    assert sorted(c) == ["hidden_0", "out"]
    assert c["hidden_0"]["kernel"].shape == (4, 7, 6)
