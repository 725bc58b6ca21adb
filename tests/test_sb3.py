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
