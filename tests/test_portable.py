"""Saved files restore on another machine's devices.

orbax records each array's device when it saves. A run, encoder or classifier written
on one machine (a laptop's CPU) must restore on another (a GPU), where that device does
not exist. Here the writer is a process with three CPU devices that keeps every array
on the third one, ``cpu:2``; the reader, this test's process, has fewer, so the recorded
device is missing, as a CPU's would be on a GPU machine.
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np

WRITER = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    import jax, jax.numpy as jnp, numpy as np
    assert len(jax.devices()) == 3
    dev = jax.devices()[2]
    from uavjax.checkpoint import Checkpointer
    from uavjax.classifier import AvoidanceMLP, ClassifierConfig, save_classifier
    from uavjax.encoder import Encoder, EncoderConfig, save_encoder
    out = Path(sys.argv[1])
    on = lambda t: jax.device_put(t, dev)
    ecfg = EncoderConfig()
    enc = on(Encoder(ecfg).init(jax.random.key(1), jnp.zeros((48, 48)))["params"])
    save_encoder(out / "enc", enc, on(jnp.full((ecfg.features,), 2.0)), ecfg,
                 {"height": 48, "width": 48})
    ccfg = ClassifierConfig()
    mlp = AvoidanceMLP(ccfg.hidden).init(jax.random.key(2), jnp.zeros((1, 5, 20)))["params"]
    save_classifier(out / "clf", on({"mlp": mlp, "mean": jnp.zeros((5, 20)),
                                     "std": jnp.ones((5, 20))}), ccfg,
                    {"history": 5, "feature_size": 20})
    state = on({"w": jnp.arange(6.0).reshape(2, 3), "key": jax.random.key(3)})
    ck = Checkpointer(out / "ckpt"); ck.save(7, state, {"chunk": 7}); ck.close()
    assert all(x.devices() == {dev} for x in jax.tree.leaves(state))
    x = np.random.default_rng(0).normal(size=(4, 5, 20)).astype(np.float32)
    from uavjax.classifier import make_predict
    want = {
        "enc": np.asarray(jax.tree.leaves(enc)[0]).ravel()[:8].tolist(),
        "clf": np.asarray(make_predict(ccfg)(jax.device_get(
            {"mlp": mlp, "mean": jnp.zeros((5, 20)), "std": jnp.ones((5, 20))}),
            x)).tolist(),
        "key": np.asarray(jax.random.key_data(state["key"])).tolist(),
    }
    np.save(out / "x.npy", x)
    (out / "want.json").write_text(json.dumps(want))
""")


def test_files_written_on_another_device_restore_here(tmp_path):
    import jax
    import jax.numpy as jnp

    from uavjax.checkpoint import Checkpointer
    from uavjax.classifier import load_classifier
    from uavjax.encoder import load_encoder_params

    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=3",
           "JAX_PLATFORMS": "cpu"}
    done = subprocess.run([sys.executable, "-c", WRITER, str(tmp_path)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    want = json.loads((tmp_path / "want.json").read_text())
    assert len(jax.devices()) < 3  # this process lacks the writer's cpu:2

    params, scale, _, _ = load_encoder_params(tmp_path / "enc")
    np.testing.assert_array_equal(np.asarray(jax.tree.leaves(params)[0]).ravel()[:8],
                                  want["enc"])
    np.testing.assert_array_equal(np.asarray(scale), 2.0)

    loaded = load_classifier(tmp_path / "clf")
    x = np.load(tmp_path / "x.npy")
    np.testing.assert_allclose(np.asarray(loaded(jnp.asarray(x))), want["clf"],
                               rtol=1e-6)

    like = {"w": jnp.zeros((2, 3)), "key": jax.random.key(0)}
    ck = Checkpointer(tmp_path / "ckpt")
    try:
        state, meta = ck.restore(like)
    finally:
        ck.close()
    np.testing.assert_array_equal(np.asarray(state["w"]), np.arange(6.0).reshape(2, 3))
    np.testing.assert_array_equal(np.asarray(jax.random.key_data(state["key"])),
                                  want["key"])
    assert meta["chunk"] == 7
