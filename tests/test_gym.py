"""The gymnasium adapters: gymnasium's own env checker, vector env = loop of single envs,
no recompiles, bad input."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uavjax.gym as ugym


@pytest.fixture(scope="module")
def urban():
    """``gymnasium.make("uavjax/Urban-v0")``: the registered id, wrappers and all."""
    env = gymnasium.make("uavjax/Urban-v0")
    yield env
    env.close()


def _forward_actions(rng, n, shape=()):
    a = rng.uniform(-1, 1, (n, *shape, 3)).astype(np.float32)
    a[..., 0] = np.abs(a[..., 0])  # fly away from the start so episodes end
    return a


def test_every_preset_and_mode_is_registered():
    assert len(ugym.ENV_IDS) == 6
    for env_id, (scene, obs) in ugym.ENV_IDS.items():
        spec = gymnasium.spec(env_id)
        assert spec.entry_point == "uavjax.gym:UAVEnv"
        assert spec.vector_entry_point == "uavjax.gym:UAVVectorEnv"
        assert (spec.kwargs["scene"], spec.kwargs["obs"]) == (scene, obs)
    assert {"uavjax/Urban-v0", "uavjax/ForestDepth-v0"} <= set(ugym.ENV_IDS)


def test_check_env_passes_without_warnings_and_never_recompiles(urban):
    env = urban.unwrapped
    assert isinstance(env, ugym.UAVEnv)
    assert env.observation_space.shape == (20,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space == gymnasium.spaces.Box(-1, 1, (3,), np.float32)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    # Episodes that end, through the registered wrappers; list actions too.
    rng = np.random.default_rng(0)
    urban.reset(seed=1)
    ends = 0
    for a in _forward_actions(rng, 80):
        obs, reward, term, trunc, info = urban.step(a.tolist())
        assert obs.dtype == np.float32 and obs.shape == (20,)
        assert urban.observation_space.contains(obs)
        assert isinstance(reward, float) and np.isfinite(reward)
        if term or trunc:
            ends += 1
            assert info["is_success"] == (info["arrived"] > 0)
            urban.reset()
    assert ends >= 1
    assert env._reset._cache_size() == 1
    assert env._step._cache_size() == 1


def test_seeding_is_reproducible(urban):
    o1, i1 = urban.reset(seed=5)
    o2, i2 = urban.reset(seed=5)
    o3, i3 = urban.reset(seed=6)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["target"], i2["target"])
    assert not np.array_equal(i1["target"], i3["target"])


def test_vector_env_equals_a_loop_of_single_envs(urban):
    """Env i of ``reset(seed=s)`` replays ``UAVEnv.reset(seed=s + i)`` step for step,
    auto-resets (from the env's own PRNG chain) included."""
    n, steps, seed = 3, 60, 11
    uav_env = urban.unwrapped.uav_env
    venv = gymnasium.make_vec("uavjax/Urban-v0", num_envs=n, env=uav_env)
    assert isinstance(venv, ugym.UAVVectorEnv)
    assert venv.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    single = ugym.UAVEnv(env=uav_env)
    actions = _forward_actions(np.random.default_rng(1), steps, (n,))
    obs, _ = venv.reset(seed=seed)
    assert obs.shape == (n, 20) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    vec = {"obs": [obs], "reward": [], "done": [], "trunc": [], "final": []}
    for a in actions:
        obs, rew, done, trunc, info = venv.step(a)
        vec["obs"].append(obs)
        vec["reward"].append(rew)
        vec["done"].append(done)
        vec["trunc"].append(trunc)
        vec["final"].append(info["final_obs"])
        np.testing.assert_array_equal(info["_final_obs"], done | trunc)
    resets = 0
    for i in range(n):
        o, _ = single.reset(seed=seed + i)
        np.testing.assert_allclose(o, vec["obs"][0][i], atol=1e-5)
        for t in range(steps):
            o, r, d, tr, _ = single.step(actions[t, i])
            assert (d, tr) == (vec["done"][t][i], vec["trunc"][t][i]), (i, t)
            np.testing.assert_allclose(r, vec["reward"][t][i], atol=1e-4)
            np.testing.assert_allclose(o, vec["final"][t][i], atol=1e-4)
            if d or tr:
                resets += 1
                o, _ = single.reset()
            np.testing.assert_allclose(o, vec["obs"][t + 1][i], atol=1e-4)
    assert resets >= n  # every env finished at least one episode
    assert venv._step._cache_size() == 1


def test_sb3_vec_env_convention(urban):
    pytest.importorskip("stable_baselines3")
    venv = ugym.UAVVectorEnv(3, env=urban.unwrapped.uav_env)  # compiled above
    sb3 = ugym.sb3_vec_env(venv)
    sb3.seed(11)
    obs = sb3.reset()
    assert obs.shape == (3, 20)
    ended = 0
    for a in _forward_actions(np.random.default_rng(1), 60, (3,)):
        obs, rew, dones, infos = sb3.step(a)
        for i in np.flatnonzero(dones):
            ended += 1
            assert infos[i]["terminal_observation"].shape == (20,)
            assert infos[i]["episode"]["l"] >= 1
    assert ended >= 3
    # The batched env's methods and attributes, once for every index asked for.
    out = sb3.env_method("reset", seed=5, indices=[0, 2])
    assert len(out) == 2 and out[0] is out[1]
    np.testing.assert_array_equal(out[0][0], venv.reset(seed=5)[0])
    assert sb3.get_attr("num_envs") == [3, 3, 3]
    with pytest.raises(AttributeError, match="no method 'fly_home'"):
        sb3.env_method("fly_home")


def test_bad_input_is_a_one_line_error(urban):
    urban.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(3,\), got \(2,\)"):
        urban.unwrapped.step(np.zeros(2))
    with pytest.raises(ValueError, match="unknown preset 'mars'"):
        ugym.UAVEnv("mars")
    with pytest.raises(ValueError, match="unknown preset 'mars'"):
        gymnasium.make("uavjax/Urban-v0", scene="mars")
    with pytest.raises(ValueError, match="encoder: 'fancy'"):
        ugym.UAVEnv(obs="depth", encoder="fancy")
    with pytest.raises(ValueError, match="render_mode"):
        ugym.UAVEnv(env=urban.unwrapped.uav_env, render_mode="human")
    with pytest.raises(RuntimeError, match="call reset"):
        ugym.UAVEnv(env=urban.unwrapped.uav_env).step(np.zeros(3))
    with pytest.raises(ValueError, match="seed must be >= 0"):
        urban.unwrapped.reset(seed=-1)
    venv = ugym.UAVVectorEnv(3, env=urban.unwrapped.uav_env)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 3\)"):
        venv.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="2 seeds for 3 envs"):
        venv.reset(seed=[1, 2])
    # Non-finite actions are accepted and counted (SPEC §12), not an error.
    urban.reset(seed=0)
    obs, _, _, _, info = urban.step(np.array([np.nan, 0.0, np.inf], np.float32))
    assert np.all(np.isfinite(obs)) and info["nonfinite_action"] == 1.0


def test_render_rgb_array(urban):
    env = ugym.UAVEnv(env=urban.unwrapped.uav_env, render_mode="rgb_array")
    assert env.render() is None  # nothing to draw before reset
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([1.0, 0.0, 0.0], np.float32))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 10  # a picture, not a blank canvas
    assert env._step._cache_size() == 1  # shares the compiled step of the fixture


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["uavjax/RuralDepth-v0", "uavjax/Forest-v0"])
def test_check_env_other_presets_and_depth(env_id):
    """Another preset in each mode; depth with the raw raster (no encoder to train)."""
    scene, obs = ugym.ENV_IDS[env_id]
    kwargs = {"encoder": None} if obs == "depth" else {}
    env = gymnasium.make(env_id, **kwargs)
    size = 1 + 48 * 48 + 8 if obs == "depth" else 20
    assert env.observation_space.shape == (size,)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    assert env.unwrapped.uav_env.config.scene.name == scene


@pytest.mark.slow
def test_depth_with_an_encoder_gives_49_values():
    """A callable encoder [H, W] -> [40] (a stand-in for the trained CNN)."""
    import jax.numpy as jnp

    def encoder(raster):
        return jnp.mean(raster.reshape(40, -1), axis=-1)

    venv = ugym.UAVVectorEnv(4, "urban", "depth", encoder=encoder,
                             sensors={"depth_width": 20, "depth_height": 20})
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (4, 49) and venv.single_observation_space.shape == (49,)
    obs, *_ = venv.step(np.tile([1.0, 0.0, 0.0], (4, 1)))
    assert venv.observation_space.contains(obs)
