"""The training CLI: flags, errors, determinism, kill + resume, divergence."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from uavjax.cli import train
from uavjax.pipeline.train_run import EPISODE_FIELDS, EXIT_DIVERGED

TINY = ["--num-envs", "8", "--no-progress", "train.chunk_iters=10",
        "train.warmup_steps=80", "train.eval_trials=4", "train.checkpoint_every=1",
        "train.buffer_capacity=4000", "train.updates_per_iter=2",
        "agent.batch_size=32", "agent.actor_hidden=[16,16]",
        "agent.critic_hidden=[16,16]", "env.max_steps=40"]


def run_cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "uavjax.train", *args],
                          capture_output=True, text=True, **kw)


def main_error(args, capsys):
    """``(exit code, stderr)`` of ``train.main(args)`` in this process (argparse's
    errors exit; the others return): a bad flag costs no interpreter start."""
    capsys.readouterr()
    try:
        code = train.main(args)
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err


def read_jsonl(path):
    return [json.loads(x) for x in path.read_text().splitlines()]


TIMING = {"wall_s", "env_steps_per_s", "updates_per_s"}


@pytest.mark.parametrize("args, needle", [
    (["--num-envs", "0"], "--num-envs: must be >= 1"),
    (["--algo", "ppo"], "argument --algo: invalid choice: 'ppo'"),
    (["--scene", "moon"], "unknown preset 'moon'"),
    (["agent.bogus=1"], "agent.bogus: unknown key"),
    (["agent.actor_lr=-1"], "agent.actor_lr: must be > 0.0"),
    (["env.rewards.kind=nice"], "env.rewards.kind: 'nice' is not one of"),
    (["bogus=1"], "the key must start with train., agent., env. or encoder."),
    (["--avoidance", "oracle"], "--avoidance: 'oracle' is not one of"),
    (["--resume"], "--resume needs --run-dir"),
])
def test_bad_flags_give_one_line_error(args, needle, tmp_path, capsys, monkeypatch):
    # In this process (test_bad_config_file checks a real ``python -m uavjax.train``'s
    # whole stderr); from tmp_path, as a relative default run dir would land there.
    monkeypatch.chdir(tmp_path)
    code, err = main_error([*args, "--run-dir", str(tmp_path / "r")]
                           if "--resume" not in args else args, capsys)
    assert code == 2, err
    lines = [ln for ln in err.strip().splitlines() if "warp" not in ln]
    assert len(lines) == 1, err
    assert lines[0].startswith("error:") and needle in lines[0], lines[0]
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())
    assert not (tmp_path / "runs").exists()


def test_bad_config_file(tmp_path):
    """In a subprocess: the whole stderr of the command is the one error line."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text("trian:\n  seed: 1\n")
    r = run_cli(["--config", str(cfg), "--run-dir", str(tmp_path / "r")])
    lines = [ln for ln in r.stderr.strip().splitlines() if "warp" not in ln]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith("error:") and "trian: unknown section" in lines[0]


def check_trial_records(records, metrics, *, eval_seed):
    """Per-trial records (issue 20): one line per trial, with the model and seed ids, from
    which the evaluation's numbers are recomputed here with NumPy alone."""
    assert [r["trial"] for r in records] == list(range(metrics["trials"]))
    assert {r["eval_seed"] for r in records} == {eval_seed}
    assert len({(r["model"], r["run_seed"]) for r in records}) == 1
    outcome = np.array([r["outcome"] for r in records])
    steps = np.array([r["steps"] for r in records], float)
    start, target = (np.array([r[k] for r in records]) for k in ("start", "target"))
    dist = np.array([r["distance"] for r in records])
    np.testing.assert_allclose(dist, np.linalg.norm(target - start, axis=1), rtol=1e-5)
    ok = outcome == "success"
    assert metrics["sr"] == pytest.approx(ok.mean())
    assert metrics["collision_rate"] == pytest.approx((outcome == "collision").mean())
    assert metrics["timeout_rate"] == pytest.approx((outcome == "timeout").mean())
    assert metrics["mean_steps"] == pytest.approx(steps.mean())
    assert metrics["mean_return"] == pytest.approx(np.mean([r["return"] for r in records]),
                                                   rel=1e-5)
    final = np.array([r["final"] for r in records])
    # Arrival is within 10 m somewhere along the last step, which is at most
    # 0.5 s × |(10, 3)| m/s ≈ 5.2 m long: where a success ended is within 16 m.
    assert np.all(np.linalg.norm(final[ok] - target[ok], axis=1) <= 16.0)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs") / "a"
    assert train.main([*TINY, "--total-episodes", "24", "--run-dir", str(d)]) == 0
    return d


def test_run_dir_contents(finished_run):
    d = finished_run
    for name in ("config.yaml", "metrics.jsonl", "episodes.csv", "eval.json"):
        assert (d / name).is_file(), name
    rows = (d / "episodes.csv").read_text().splitlines()
    assert rows[0] == ",".join(EPISODE_FIELDS)
    assert len(rows) - 1 >= 24
    assert [int(r.split(",")[0]) for r in rows[1:]] == list(range(1, len(rows)))
    ev = json.loads((d / "eval.json").read_text())
    assert ev["trials"] == 4 and 0.0 <= ev["sr"] <= 1.0
    check_trial_records(read_jsonl(d / "eval_trials.jsonl"), ev, eval_seed=12345)
    m = read_jsonl(d / "metrics.jsonl")
    assert [x["chunk"] for x in m] == list(range(1, len(m) + 1))
    assert any("loss/critic_loss" in x for x in m)
    # The same directory is refused without --resume.
    assert train.main([*TINY, "--run-dir", str(d)]) == 2


def test_same_seed_same_metrics(finished_run, tmp_path):
    d = tmp_path / "b"
    assert train.main([*TINY, "--total-episodes", "24", "--run-dir", str(d)]) == 0
    assert (d / "episodes.csv").read_text() == (finished_run / "episodes.csv").read_text()
    a = [{k: v for k, v in x.items() if k not in TIMING}
         for x in read_jsonl(finished_run / "metrics.jsonl")]
    b = [{k: v for k, v in x.items() if k not in TIMING}
         for x in read_jsonl(d / "metrics.jsonl")]
    assert a == b


@pytest.mark.slow
def test_sigkill_then_resume_keeps_metrics(tmp_path):
    d = tmp_path / "k"
    args = [*TINY, "--total-episodes", "400", "--run-dir", str(d)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "uavjax.train", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpts = d / "checkpoints"
    deadline = time.time() + 300
    while time.time() < deadline:
        steps = [p for p in ckpts.glob("*") if p.name.isdigit()] if ckpts.exists() else []
        if any(int(p.name) >= 3 for p in steps):
            break
        time.sleep(0.5)
    else:
        proc.kill()
        pytest.fail("no checkpoint within 300 s")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = read_jsonl(d / "metrics.jsonl")
    assert before, "metrics were written before the kill"
    r = run_cli(["--resume", "--run-dir", str(d), "--total-episodes", "60"], env=env)
    assert r.returncode == 0, r.stderr
    assert "resumed from chunk" in r.stdout
    after = read_jsonl(d / "metrics.jsonl")
    chunks = [x["chunk"] for x in after]
    assert chunks == list(range(1, len(after) + 1))  # no gap, no duplicate
    # Every line up to the resumed checkpoint is kept verbatim.
    resumed = int(r.stdout.split("resumed from chunk ")[1].split()[0])
    assert after[:resumed] == before[:resumed]
    eps = (d / "episodes.csv").read_text().splitlines()[1:]
    assert [int(e.split(",")[0]) for e in eps] == list(range(1, len(eps) + 1))
    assert len(eps) >= 60 and (d / "eval.json").is_file()


def test_nan_loss_stops_and_keeps_last_good_checkpoint(tmp_path, capsys):
    d = tmp_path / "n"
    # Absurd learning rates blow the networks up once updates start (chunk 2); chunk 1
    # (warm-up only) was checkpointed.
    code = train.main([*TINY, "--total-episodes", "1000", "--run-dir", str(d),
                       "train.warmup_steps=120", "agent.actor_lr=1e30",
                       "agent.critic_lr=1e30"])
    err = capsys.readouterr().err
    assert code == EXIT_DIVERGED
    assert "training diverged: non-finite loss" in err
    steps = sorted(int(p.name) for p in (d / "checkpoints").glob("*")
                   if p.name.isdigit())
    assert steps and not (d / "eval.json").exists()
    line = [ln for ln in err.splitlines() if "diverged" in ln][0]
    assert f"(chunk {steps[-1]})" in line
