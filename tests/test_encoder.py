"""The depth encoder: the paper's shapes, convolutions against lax, save/load, the
depth observation of the env, and how training finds its encoder."""

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax import encoder as enc
from uavjax.config import ConfigError
from uavjax.encoder import (
    Autoencoder,
    Conv,
    DepthTorso,
    Encoder,
    StridedConv,
    encoder_config,
    encoder_for_env,
    encoder_info,
    load_encoder,
    map_sizes,
    save_encoder,
)

CFG = encoder_config()
SMALL = {"sensors": {"depth_width": 16, "depth_height": 16}}


def _rasters(seed, n, h, w):
    return jnp.asarray(np.random.default_rng(seed).uniform(size=(n, h, w)), jnp.float32)


def _random_params(module, *inputs, seed=0):
    """Params of the right shapes, drawn in NumPy: no init to compile (seconds each)."""
    rng = np.random.default_rng(seed)
    shapes = jax.eval_shape(module.init, jax.random.key(0), *inputs)["params"]

    def draw(s):
        fan_in = int(np.prod(s.shape[:-1])) if len(s.shape) > 1 else 1
        return jnp.asarray(rng.normal(size=s.shape) / np.sqrt(fan_in), s.dtype)

    return jax.tree.map(draw, shapes)


@pytest.fixture(scope="module")
def saved16(tmp_path_factory):
    """``(path, params, scale)`` of a random, saved 16 × 16 encoder."""
    path = tmp_path_factory.mktemp("enc") / "e16"
    params = _random_params(Encoder(CFG), jnp.zeros((16, 16)))
    scale = jnp.linspace(1.0, 3.0, CFG.features)
    save_encoder(path, params, scale, CFG, {"height": 16, "width": 16})
    return path, params, scale


def _map_shapes(hw, batch):
    """Shapes of the sown feature maps and of the features, without computing."""
    model = Encoder(CFG)
    x = jax.ShapeDtypeStruct((*batch, *hw), jnp.float32)
    params = jax.eval_shape(model.init, jax.random.key(0), x)
    feats, state = jax.eval_shape(
        lambda p, x: model.apply(p, x, mutable=["intermediates"]), params, x
    )
    return feats.shape, {k: v[0].shape for k, v in state["intermediates"].items()}


@pytest.mark.parametrize("hw", [(48, 48), (32, 40), (30, 27)])
def test_feature_map_shapes(hw):
    feats, maps = _map_shapes(hw, (3,))
    assert feats == (3, 40)
    assert maps == {k: (3, *s) for k, s in map_sizes(CFG, *hw).items()}
    assert _map_shapes(hw, ())[0] == (40,)  # one raster, no batch axis
    if hw == (48, 48):  # the paper's maps, channels last: 16 × 48 × 48, 32 × 12 × 12
        assert maps["after_conv1"] == (3, 48, 48, 16)
        assert maps["after_conv2"] == (3, 12, 12, 32)
        assert maps["after_pool"] == (3, 6, 6, 32)
    ae = Autoencoder(CFG, *hw)
    x = jax.ShapeDtypeStruct((2, *hw), jnp.float32)
    assert jax.eval_shape(
        ae.apply, jax.eval_shape(ae.init, jax.random.key(0), x), x
    ).shape == (2, *hw)


def test_features_are_finite_and_batch_independent():
    model = Encoder(CFG)
    x = _rasters(0, 4, 48, 48).at[0].set(1.0).at[1].set(0.0)  # empty; touching
    feats = jax.jit(model.apply)({"params": _random_params(model, x)}, x)
    assert feats.shape == (4, 40)
    assert bool(jnp.all(jnp.isfinite(feats))) and bool(jnp.all(feats >= 0.0))
    assert not np.allclose(feats[2], feats[3])


@pytest.mark.parametrize(
    "module, strides", [(Conv(5, 3), 1), (Conv(4, 5), 1), (StridedConv(6, 4), 4)]
)
def test_patch_convs_equal_lax_convolution(module, strides):
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.normal(size=(2, 13, 10, 3)), jnp.float32)
    v = {"params": _random_params(module, x)}
    ref = (
        jax.lax.conv_general_dilated(
            x,
            v["params"]["kernel"],
            (strides, strides),
            "SAME",
            dimension_numbers=("NHWC", "HWIO", "NHWC"),
            precision="highest",
        )
        + v["params"]["bias"]
    )
    got = jax.jit(module.apply)(v, x)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)


def test_save_load_round_trip_and_depth_torso(saved16, tmp_path):
    path, params, scale = saved16
    apply_fn, cfg = load_encoder(path)
    assert cfg == CFG and encoder_info(path)["height"] == 16
    raw, raw_scale, _, _ = enc.load_encoder_params(path)
    jax.tree.map(np.testing.assert_array_equal, raw, params)
    np.testing.assert_array_equal(raw_scale, scale)
    x = _rasters(3, 5, 16, 16)
    # The end-to-end torso, seeded with the saved params, gives the same features
    # (before the saved normalisation) and passes d₁ and φ, ζ through.
    obs = jnp.concatenate(
        [jnp.full((5, 1), 0.3), x.reshape(5, -1), jnp.full((5, 8), 0.7)], axis=-1
    )
    torso = DepthTorso(CFG, 16, 16)
    out = jax.jit(torso.apply)({"params": {"encoder": params}}, obs)
    assert out.shape == (5, 49)
    np.testing.assert_allclose(out[:, 0], 0.3)
    np.testing.assert_allclose(out[:, -8:], 0.7)
    np.testing.assert_allclose(
        np.asarray(jax.jit(apply_fn)(x)),
        np.asarray(out[:, 1:41] / scale),
        rtol=1e-6,
        atol=1e-7,
    )
    # Saving over an encoder replaces it and leaves no temporary directories behind.
    save_encoder(tmp_path / "e", params, scale, CFG, {"height": 16, "width": 16})
    save_encoder(
        tmp_path / "e",
        params,
        scale,
        CFG,
        {"height": 16, "width": 16, "note": "second"},
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e"]
    assert encoder_info(tmp_path / "e")["note"] == "second"


def _copy(saved, dest, **meta):
    """A copy of a saved encoder with ``meta`` written over its record."""
    shutil.copytree(saved, dest)
    if meta:
        record = json.loads((dest / "encoder.json").read_text())
        (dest / "encoder.json").write_text(json.dumps({**record, **meta}))
    return dest


def test_bad_paths_are_one_line_errors(saved16, tmp_path):
    with pytest.raises(ConfigError, match="is not a saved encoder") as e:
        load_encoder(tmp_path / "missing")
    assert "\n" not in str(e.value)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "encoder.json").write_text("{not json")
    with pytest.raises(ConfigError, match="cannot read"):
        load_encoder(tmp_path / "junk")
    with pytest.raises(ConfigError, match="not a uavjax-encoder/1 record"):
        load_encoder(_copy(saved16[0], tmp_path / "old", format="other/0"))
    with pytest.raises(ConfigError, match="cannot restore") as e:
        load_encoder(_copy(saved16[0], tmp_path / "e", width=20))
    assert "\n" not in str(e.value)
    apply_fn, _ = load_encoder(saved16[0])
    with pytest.raises(ConfigError, match="encodes 16x16 rasters, got 8x8"):
        apply_fn(jnp.zeros((8, 8)))


def test_config_errors():
    with pytest.raises(ConfigError, match="encoder.conv1_kernel: must be odd"):
        encoder_config(overrides={"conv1_kernel": 4})
    with pytest.raises(ConfigError, match="encoder.pretrain.bogus: unknown key"):
        encoder_config(overrides={"pretrain": {"bogus": 1}})


def test_depth_observation(saved16):
    from uavjax.env import make_env

    env = make_env("urban", obs="depth", encoder=load_encoder(saved16[0])[0], **SMALL)
    assert env.obs_size == env.feature_size == 49
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    s = reset(jax.random.key(0))
    for i in range(3):
        s = step(s, jnp.array([1.0, 0.0, 0.2 * i]))
        obs = np.asarray(s.obs)
        assert obs.shape == (49,) and np.all(np.isfinite(obs))
        assert 0.0 <= obs[0] <= 1.0  # d₁ / range
        assert np.all(obs[1:41] >= 0.0)  # c, after the ReLU
        assert s.info["depth"].shape == (16, 16)
    assert step._cache_size() == 1 and reset._cache_size() == 1


def test_ensure_encoder_pretrains_once_and_encoder_for_env_never(saved16, tmp_path,
                                                                  monkeypatch):
    """``pretraining.ensure_encoder`` pre-trains into the cache on a miss (once);
    ``encoder_for_env`` (what building an env or a trainer calls) only loads, and on a
    miss is a one-line error saying how to pre-train."""
    from uavjax import pretraining
    from uavjax.env import env_config

    assert encoder_for_env(env_config("urban")) is None  # sensors mode
    env_cfg = env_config("urban", {"obs": "depth", **SMALL})
    cfg = encoder_config(overrides={"cache_dir": str(tmp_path / "cache")})
    calls = []

    def fake_pretrain(env_cfg, cfg, out, **kw):
        calls.append(out)
        _copy(saved16[0], out)
        return {"heldout_mse": 0.001, "baseline_mse": 0.04}

    monkeypatch.setattr(pretraining, "pretrain", fake_pretrain)
    with pytest.raises(ConfigError, match="none cached for urban 16x16 .* python -m "
                       "uavjax.pretrain_encoder --scene urban"):
        encoder_for_env(env_cfg, cfg)
    assert calls == [] and not enc.cached(env_cfg, cfg)
    logs = []
    p1 = pretraining.ensure_encoder(env_cfg, cfg, log=logs.append)
    p2 = pretraining.ensure_encoder(env_cfg, cfg, log=logs.append)
    assert p1 == p2 == calls[0] and enc.cached(env_cfg, cfg)
    f1 = encoder_for_env(env_cfg, cfg, log=logs.append)
    f2 = encoder_for_env(env_cfg, cfg, log=logs.append)
    assert len(calls) == 1 and calls[0] == enc.cache_path(env_cfg, cfg)
    assert calls[0].name.startswith("urban-16x16-")
    assert any("pre-training" in m for m in logs)
    x = jnp.full((16, 16), 0.5)
    a, b = jax.jit(lambda x: (f1(x), f2(x)))(x)
    np.testing.assert_array_equal(a, b)
    # Another encoder config or raster size is another cache entry; where is not.
    for other_env, other in [
        (
            env_cfg,
            encoder_config(
                overrides={"cache_dir": str(tmp_path / "cache"), "hidden": 64}
            ),
        ),
        (env_config("urban", {"obs": "depth"}), cfg),
    ]:
        assert enc.cache_path(other_env, other) != calls[0]
    moved = encoder_config(overrides={"cache_dir": str(tmp_path / "c2")})
    assert enc.cache_path(env_cfg, moved).name == calls[0].name
    # An explicit path wins; one of another raster size is a clear error.
    big = _copy(saved16[0], tmp_path / "big", height=48, width=48)
    with pytest.raises(ConfigError, match="encodes 48x48 rasters but the env renders"):
        encoder_for_env(env_cfg, encoder_config(overrides={"path": str(big)}))
    with pytest.raises(ConfigError, match="is not a saved encoder"):
        encoder_for_env(
            env_cfg, encoder_config(overrides={"path": str(tmp_path / "no")})
        )
    assert len(calls) == 1


def test_trainer_finds_the_cached_encoder(saved16, tmp_path, monkeypatch):
    from uavjax.training import make_trainer, run_config

    monkeypatch.setenv("HOME", str(tmp_path))
    cfg = run_config(
        obs="depth",
        num_envs=2,
        overrides=[
            "env.sensors.depth_width=16",
            "env.sensors.depth_height=16",
            "agent.actor_hidden=[8]",
            "agent.critic_hidden=[8]",
            "train.buffer_capacity=16",
        ],
    )
    path = enc.cache_path(cfg.env, encoder_config())
    assert str(path).startswith(str(tmp_path))
    _copy(saved16[0], path)
    assert make_trainer(cfg).obs_size == 49


@pytest.mark.slow  # the only fast-tier depth training (≈ 100 s of CI); .ci/slow runs it
def test_train_cli_keeps_a_copy_of_the_encoder(saved16, tmp_path):
    """``--encoder DIR``: the run dir holds the encoder it used and config.yaml names it;
    a bad DIR or a sensors run is a one-line error."""
    import yaml

    from uavjax.cli.train import main

    run = tmp_path / "run"
    flags = ["--obs", "depth", "--num-envs", "2", "--total-episodes", "1",
             "--no-progress", "env.sensors.depth_width=16", "env.sensors.depth_height=16",
             "env.max_steps=3", "agent.actor_hidden=[8]", "agent.critic_hidden=[8]",
             "agent.batch_size=4", "train.buffer_capacity=64", "train.warmup_steps=4",
             "train.chunk_iters=2", "train.eval_trials=2"]
    assert main([*flags, "--encoder", str(saved16[0]), "--run-dir", str(run)]) == 0
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["encoder"]["path"] == str((run / "encoder").resolve())
    assert (run / "encoder" / "encoder.json").read_bytes() == (
        saved16[0] / "encoder.json").read_bytes()
    assert main(["--encoder", str(tmp_path / "none"), "--run-dir", str(tmp_path / "r2")]) == 2
    assert main(["--encoder", str(saved16[0]), "--run-dir", str(tmp_path / "r3")]) == 2
    assert not (tmp_path / "r2").exists() and not (tmp_path / "r3").exists()
