"""stable-baselines3 trains on the gymnasium adapters (slow: a few hundred TD3 steps)."""

import gymnasium
import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

import uavjax.gym as ugym  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def one_torch_thread():
    """torch's default (a thread per core) spin-waits badly on a shared 2-core machine."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _small_td3(env, **kw):
    return sb3.TD3("MlpPolicy", env, learning_starts=100, batch_size=64,
                   buffer_size=10_000, policy_kwargs={"net_arch": [32, 32]}, seed=0,
                   device="cpu", **kw)


def test_td3_on_the_vector_adapter():
    venv = ugym.sb3_vec_env(gymnasium.make_vec("uavjax/Urban-v0", num_envs=8))
    model = _small_td3(venv, train_freq=1, gradient_steps=1)
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=400)
    assert model.num_timesteps >= 400
    assert model.replay_buffer.size() * 8 >= 400  # 8 envs write a row each
    after = list(model.actor.parameters())
    assert any(not np.allclose(a.detach(), b) for a, b in zip(after, before,
                                                               strict=True))
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (8, 3) and np.all(np.abs(action) <= 1)
    assert len(model.ep_info_buffer) > 0  # episodes ended and were logged


def test_td3_on_the_single_env_and_sb3_env_checker():
    from stable_baselines3.common.env_checker import check_env

    env = gymnasium.make("uavjax/Urban-v0")
    check_env(env.unwrapped, warn=True)
    model = _small_td3(env)
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (3,)


def test_learn_sb3_contender_tiny(tmp_path):
    """bench_learn's ``sb3_td3`` trainer (benchmarks/learn_sb3.py) at a tiny size: the
    JAX copy of SB3's actor that flies the validations computes what torch computes,
    and the selected policy is the best of the logged validations."""
    import json
    import sys
    from pathlib import Path

    import jax.numpy as jnp
    import torch

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import learn_sb3

    d = tmp_path / "run"
    assert learn_sb3.main([
        "--seed", "0", "--run-dir", str(d), "--torch-threads", "1", "--no-compile-cache",
        "train.num_envs=4", "train.warmup_steps=24", "train.chunk_iters=5",
        "train.select_every=2", "train.eval_trials=3", "train.max_env_steps=100",
        "train.updates_per_iter=2", "agent.batch_size=16", "agent.actor_hidden=[16,8]",
        "agent.critic_hidden=[16,16]", "env.max_steps=20"]) == 0
    lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    assert [m["chunk"] for m in lines] == list(range(1, len(lines) + 1))
    assert lines[-1]["env_steps"] >= 100
    ev = json.loads((d / "eval.json").read_text())
    assert ev["trials"] == 3 and 0.0 <= ev["sr"] <= 1.0
    vals = [(m[k], m["chunk"], k) for m in lines for k in ("val/sr", "val/target_sr")
            if k in m]
    assert len(vals) >= 4  # at least one validation along the way, and the last
    best_sr = max(v[0] for v in vals)
    assert ev["selected"]["validation_sr"] == best_sr
    assert any(v[1] == ev["selected"]["chunk"] and v[0] == best_sr for v in vals)

    # The JAX MLP of learn_sb3 against the torch actor of an SB3 TD3.
    env = gymnasium.make("uavjax/Urban-v0")
    model = _small_td3(env)
    obs = np.random.default_rng(0).normal(size=(5, env.observation_space.shape[0]))
    with torch.no_grad():
        want = model.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy()
    got = np.asarray(learn_sb3.mlp_act(learn_sb3.actor_params(model.actor),
                                       jnp.asarray(obs, jnp.float32)))
    np.testing.assert_allclose(got, want, atol=1e-5)
