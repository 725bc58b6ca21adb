"""What a fresh install must do, from any working directory: the drift check's subset.

`.ci/run` runs these (``-m smoke``) a second time in a fresh venv holding a built wheel of
uavjax (not the working tree) with the newest dependency versions the bounds in
``pyproject.toml`` allow, so an upstream release that breaks uavjax shows there before a
user meets it. Each test starts ``python -m uavjax…`` in an empty temporary directory, so
nothing is read from the repository: the configs must come from the installed package.

* ``import uavjax`` prints nothing (MJX 4.x's optional-Warp notices are dropped);
* MJX against MuJoCo's C ``mj_step`` on uavjax's own point-mass model (a mismatched
  MuJoCo / MJX pair fails here first);
* a short training run, its checkpoint, and a resume that continues it.
"""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from test_train import TINY

from uavjax.dynamics import DynamicsConfig, make_dynamics

pytestmark = pytest.mark.smoke

# The training runs use test_train's TINY flags, flag for flag: the same programs, so in
# a test run whichever of the two files compiles second reads them from the shared cache.


def run_module(module, args, cwd):
    """``python -m module args`` in ``cwd`` with this interpreter (and its uavjax)."""
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_import_prints_nothing(tmp_path):
    r = subprocess.run([sys.executable, "-c", "import uavjax, uavjax.dynamics"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == "", (r.stdout, r.stderr)


def test_mjx_point_mass_matches_c_mj_step():
    cfg = DynamicsConfig()
    dyn = make_dynamics(cfg)
    v_cmd = np.array([3.0, -2.0, 1.0])
    state = dyn.init(jnp.array([1.0, 2.0, 10.0]), jnp.zeros(3))
    state = jax.jit(dyn.step)(state, jnp.asarray(v_cmd, jnp.float32))
    # The same MJCF in MuJoCo's C library, the same sub-steps and controls.
    model = dyn.model
    data = mujoco.MjData(model)
    data.qpos[:] = [1.0, 2.0, 10.0]
    data.ctrl[:] = v_cmd
    for _ in range(cfg.substeps):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(np.asarray(state.qpos), data.qpos, rtol=0, atol=2e-5)
    np.testing.assert_allclose(np.asarray(state.qvel), data.qvel, rtol=0, atol=2e-5)
    # The servo moved the body (a broken actuator model would leave it at rest).
    assert data.qvel[0] > 1.0 and data.qvel[1] < -0.5


def test_train_then_resume_from_an_empty_directory(tmp_path):
    run = tmp_path / "run"
    r = run_module("uavjax.train", [*TINY, "--total-episodes", "4", "--run-dir", "run"],
                   cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("config.yaml", "metrics.jsonl", "episodes.csv", "eval.json"):
        assert (run / name).is_file(), name
    assert any((run / "checkpoints").iterdir())
    first = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    episodes = first[-1]["episodes"]
    assert episodes >= 4
    # The checkpoint round trip: a resume continues the run where it stopped.
    r = run_module("uavjax.train", [*TINY, "--total-episodes", str(episodes + 8),
                                    "--resume", "--run-dir", "run"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert lines[: len(first)] == first
    assert [x["chunk"] for x in lines] == list(range(1, len(lines) + 1))
    assert lines[-1]["episodes"] >= episodes + 8
