"""benchmarks/learn_grid.py: the summary's numbers against hand computations on
synthetic run directories, a resumed grid skipping finished runs, one-line errors for
bad arms files. No training: the runs are files written here, and the "trainer" a
resumed grid starts is a stand-in script that writes them."""

import json
import math
import stat
import sys
from pathlib import Path

import pytest
import yaml
from scipy import stats as sps

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
import learn_grid as lg  # noqa: E402

from uavjax.config import ConfigError  # noqa: E402


def _grid_file(tmp_path, **over):
    data = {"name": "toy", "title": "Toy grid", "seeds": 3, "reference": "a",
            "train": ["--scene", "open", "--num-envs", "4"],
            "arms": [{"name": "a", "train": ["--total-episodes", "2"]},
                     {"name": "b", "train": "--algo ddpg --total-episodes 2",
                      "evaluations": {"rand": ["--randomize", "on"]}}]}
    data.update(over)
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _eval(sr, trials=20, **extra):
    return {"trials": trials, "sr": sr, "sr_low": 0.0, "sr_high": 1.0,
            "weighted_ass": 100.0, "mean_steps_success": 90.0, "mean_steps": 120.0,
            "mean_distance": 300.0, "collision_rate": 1 - sr, "out_of_range_rate": 0.0,
            "timeout_rate": 0.0, **extra}


def _write_run(run_dir, metrics, *, file="eval.json", num_uavs=None, trials=None):
    run_dir.mkdir(parents=True, exist_ok=True)
    if num_uavs is not None:
        (run_dir / "config.yaml").write_text(yaml.safe_dump({"env": {"num_uavs":
                                                                     num_uavs}}))
    (run_dir / file).write_text(json.dumps(metrics))
    if trials is not None:
        name = "eval_trials.jsonl" if file == "eval.json" else "trials.jsonl"
        (run_dir / name).write_text("".join(json.dumps(t) + "\n" for t in trials))


def test_summary_numbers_against_hand_computation(tmp_path):
    grid = lg.load_grid(_grid_file(tmp_path, comparisons=[["b/rand", "b"]]))
    runs = tmp_path / "runs"
    # a: SR 0.50, 0.60, 0.70 of 20 trials; b: 0.70, 0.85, 0.85 (b − a: .20, .25, .15)
    for seed, (sa, sb) in enumerate([(0.5, 0.7), (0.6, 0.85), (0.7, 0.85)]):
        _write_run(runs / "a" / f"s{seed}", _eval(sa))
        _write_run(runs / "b" / f"s{seed}", _eval(sb))
    _write_run(runs / "b" / "s0" / "eval-rand", _eval(0.4), file="evaluation.json")
    data = lg.summary(grid, runs)
    a, b = data["rows"]["a"], data["rows"]["b"]
    # mean 0.6, sample sd 0.1, t(0.975, 2) = 4.302653 → half 0.1 · 4.302653 / √3
    assert sps.t.ppf(0.975, 2) == pytest.approx(4.302653, abs=1e-6)
    half = 0.1 * 4.302653 / math.sqrt(3)
    s = a["sr_across_seeds"]
    assert (s["n"], s["mean"], s["sample_sd"]) == (3, pytest.approx(0.6),
                                                   pytest.approx(0.1))
    assert (s["t95_low"], s["t95_high"]) == (pytest.approx(0.6 - half, abs=1e-6),
                                             pytest.approx(0.6 + half, abs=1e-6))
    # 10 of 20: Wilson [0.2993, 0.7007] (z = 1.96): centre 0.5, half
    # z·sqrt(.25/20 + z²/1600) / (1 + z²/20)
    run = a["runs"]["0"]
    assert run["successes"] == 10
    z = 1.959964
    w = z * math.sqrt(0.25 / 20 + z * z / 1600) / (1 + z * z / 20)
    assert (run["sr_low"], run["sr_high"]) == (pytest.approx(0.5 - w, abs=1e-6),
                                               pytest.approx(0.5 + w, abs=1e-6))
    assert run["sr_low"] == pytest.approx(0.2993, abs=1e-4)
    # b − a paired: mean 0.2, sd 0.05 → [0.2 ∓ 0.05 · 4.302653 / √3]: excludes 0
    vs = b["vs_reference"]["sr"]
    h = 0.05 * 4.302653 / math.sqrt(3)
    assert vs["difference"] == pytest.approx(0.2)
    assert (vs["low"], vs["high"]) == (pytest.approx(0.2 - h, abs=1e-6),
                                       pytest.approx(0.2 + h, abs=1e-6))
    assert vs["paired"] and vs["seeds"] == ["0", "1", "2"]
    assert vs["verdict"] == "better" and vs["claim"].startswith("no claim (3 seeds")
    assert "vs_reference" not in a
    assert [(c["row"], c["reference"]) for c in data["comparisons"]] == [
        ("b", "a"), ("b/rand", "a"), ("b/rand", "b")]
    one = data["comparisons"][2]["sr"]  # one shared seed: 0.4 − 0.7, no interval
    assert one["difference"] == pytest.approx(-0.3) and math.isnan(one["low"])
    assert one["verdict"] == "no significant difference"
    # the extra evaluation: one seed, no interval
    r = data["rows"]["b/rand"]
    assert r["seeds"] == ["0"] and math.isnan(r["sr_across_seeds"]["sample_sd"])
    assert r["vs_reference"]["sr"]["seeds"] == ["0"]
    assert "b/rand s1" in data["missing"] and "a s0" not in data["missing"]
    md = lg.markdown(data)
    assert "0.60 [0.35, 0.85], sd 0.10" in md
    assert "- b − a, SR: +0.20 [0.08, 0.32] (paired t, 3 seeds): better" in md
    assert "Not finished (row: seeds): b/rand 1, 2." in md


def test_no_difference_and_unpaired_seeds(tmp_path):
    grid = lg.load_grid(_grid_file(tmp_path))
    runs = tmp_path / "runs"
    # b − a: 0.2, 0.3, 0.1 → mean 0.2, sd 0.1: [0.2 ∓ 0.2484] holds 0
    for seed, (sa, sb) in enumerate([(0.5, 0.7), (0.6, 0.9), (0.7, 0.8)]):
        _write_run(runs / "a" / f"s{seed}", _eval(sa))
        _write_run(runs / "b" / f"s{seed}", _eval(sb))
    vs = lg.summary(grid, runs)["rows"]["b"]["vs_reference"]["sr"]
    assert vs["low"] == pytest.approx(0.2 - 0.1 * 4.302653 / math.sqrt(3), abs=1e-6)
    assert vs["verdict"] == "no significant difference"
    # only the seeds both arms finished are paired
    (runs / "a" / "s2" / "eval.json").unlink()
    vs = lg.summary(grid, runs)["rows"]["b"]["vs_reference"]["sr"]
    assert vs["seeds"] == ["0", "1"] and vs["difference"] == pytest.approx(0.25)


def test_several_uavs_per_slot_and_uav_collisions(tmp_path):
    grid = lg.load_grid(_grid_file(tmp_path))
    runs = tmp_path / "runs"
    # 4 worlds × 2 UAVs, world major: slot 0 S S S F, slot 1 S F S F
    outcome = ["success", "success", "success", "collision", "success", "success",
               "collision", "timeout"]
    trials = [{"trial": i, "outcome": o} for i, o in enumerate(outcome)]
    for seed, rate in enumerate([0.25, 0.0, 0.5]):
        _write_run(runs / "a" / f"s{seed}", _eval(5 / 8, trials=8,
                                                  uav_collision_rate=rate),
                   num_uavs=2, trials=trials)
    row = lg.summary(grid, runs)["rows"]["a"]
    run = row["runs"]["0"]
    assert run["sr_per_uav"] == [0.75, 0.5] and run["all_arrived_rate"] == 0.5
    assert run["worlds"] == 4 and run["successes"] == 5
    u = row["uav_collision_rate_across_seeds"]
    assert u["mean"] == pytest.approx(0.25) and u["sample_sd"] == pytest.approx(0.25)
    assert row["sr_per_uav_mean"] == [0.75, 0.5]
    md = lg.markdown(lg.summary(grid, runs))
    assert "UAV–UAV collision" in md and "per-UAV SR ↑: mean" in md


FAKE_TRAINER = """#!{python}
import json, sys
from pathlib import Path
argv = sys.argv[1:]
Path({calls!r}).open("a").write(" ".join(argv) + "\\n")
if argv[1] == "uavjax.train":
    run = Path(argv[argv.index("--run-dir") + 1])
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.yaml").write_text("env: {{num_uavs: 1}}\\n")
    (run / "eval.json").write_text(json.dumps({eval}))
else:
    out = Path(argv[argv.index("--out") + 1])
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluation.json").write_text(json.dumps({eval}))
"""


def test_resumed_grid_skips_finished_runs(tmp_path):
    grid = lg.load_grid(_grid_file(tmp_path, seeds=2))
    runs = tmp_path / "runs"
    calls = tmp_path / "calls.txt"
    fake = tmp_path / "fakepython"
    fake.write_text(FAKE_TRAINER.format(python=sys.executable, calls=str(calls),
                                        eval=_eval(0.5)))
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    _write_run(runs / "a" / "s0", _eval(0.5))  # done
    _write_run(runs / "b" / "s0", _eval(0.5))  # trained, eval-rand due
    (runs / "a" / "s1").mkdir(parents=True)  # killed, no config
    (runs / "b" / "s1").mkdir(parents=True)  # killed after its config
    (runs / "b" / "s1" / "config.yaml").write_text("env: {}\n")
    jobs = lg.jobs_of(grid, runs)
    todo = [j for j in jobs if not lg.job_done(j)]
    assert [(j.arm.name, j.seed) for j in todo] == [("b", 0), ("a", 1), ("b", 1)]
    statuses = lg.run_jobs(todo, 2, python=str(fake))
    assert all(v["status"] == "done" for v in statuses.values()), statuses
    lines = sorted(calls.read_text().splitlines())
    assert len(lines) == 4
    resumed = f"uavjax.train --resume --run-dir {runs / 'b' / 's1'}"
    assert any(resumed in x for x in lines)
    fresh = [x for x in lines if "--seed 1" in x]
    assert len(fresh) == 1 and "--total-episodes 2" in fresh[0]
    assert sum("uavjax.evaluate" in x and "--randomize on" in x for x in lines) == 2
    assert all(lg.job_done(j) for j in jobs)
    assert lg.run_jobs([j for j in jobs if not lg.job_done(j)], 2,
                       python=str(fake)) == {}
    assert len(calls.read_text().splitlines()) == 4


@pytest.mark.parametrize("over, message", [
    ({"arms": []}, "arms: a non-empty list of arms"),
    ({"arms": [{"name": "a", "train": ["--seed", "3"]}]},
     "arm a: train: --seed is set by the grid"),
    ({"reference": "c"}, "reference: 'c' is no arm"),
    ({"seeds": 0}, "seeds: must be >= 1"),
    ({"evaluations": {"nominal": ["--randomize", False]}},
     "evaluations.nominal: a flag read as False: quote it"),
    ({"comparisons": [["b", "z"]]}, "comparisons[0]: 'z' is no arm"),
    ({"colour": 1}, "unknown key 'colour'"),
    ({"arms": [{"name": "a"}, {"name": "a"}]}, "arm a: named twice"),
    ({"arms": [{"name": "a", "evaluations": {"x": ["--out", "d"]}}]},
     "evaluations.x: --out is set by the grid"),
    ({"arms": [{"name": "a", "train": ["--algo", "sac"]}]},
     "arm a: train: argument --algo: invalid choice"),
    ({"arms": [{"name": "a", "train": ["train.num_envz=3"]}]}, "arm a: train: "),
])
def test_bad_arms_file_is_one_line(tmp_path, capsys, over, message):
    path = _grid_file(tmp_path, **over)
    assert lg.main([str(path), "--dry-run", "--runs", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert str(path) in err


def test_missing_and_non_yaml_files(tmp_path):
    with pytest.raises(ConfigError, match="no such arms file"):
        lg.load_grid(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [\n")
    with pytest.raises(ConfigError, match="not YAML"):
        lg.load_grid(bad)


def test_time_limit_interrupts_and_a_rerun_resumes(tmp_path):
    grid = lg.load_grid(_grid_file(tmp_path, seeds=1))
    runs = tmp_path / "runs"
    fake = tmp_path / "slowpython"  # writes its config, then trains "forever"
    fake.write_text(f"#!{sys.executable}\nimport sys, time\nfrom pathlib import Path\n"
                    "a = sys.argv[1:]\nrun = Path(a[a.index('--run-dir') + 1])\n"
                    "run.mkdir(parents=True, exist_ok=True)\n"
                    "(run / 'config.yaml').write_text('env: {}\\n')\ntime.sleep(60)\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    jobs = lg.jobs_of(grid, runs)
    statuses = lg.run_jobs(jobs, 2, time_limit=1.0, python=str(fake))
    assert {v["status"] for v in statuses.values()} == {"stopped"}, statuses
    assert max(v["wall_s"] for v in statuses.values()) < 20
    assert all(not lg.job_done(j) for j in jobs)
    assert lg.train_command(jobs[0])[2:4] == ["uavjax.train", "--resume"]


def test_render_block_of_a_summary(tmp_path):
    import render_docs as rd

    grid = lg.load_grid(_grid_file(tmp_path))
    runs = tmp_path / "runs"
    for seed, (sa, sb) in enumerate([(0.5, 0.7), (0.6, 0.85), (0.7, 0.85)]):
        _write_run(runs / "a" / f"s{seed}", _eval(sa))
        _write_run(runs / "b" / f"s{seed}", _eval(sb))
    prov = {"commit": "abc1234", "device": "gpu:NVIDIA H100", "versions": {"jax": "x"},
            "date": "2026-12-17", "command": "python benchmarks/learn_grid.py g.yaml"}
    data = {**lg.summary(grid, runs), "provenance": prov}
    name, (fn, sources) = next(iter(rd.GRIDS.items()))
    assert name == "grid_traffic_speed" and sources[0].endswith("_gpu.json")
    md = fn({"benchmarks/results/grid_toy_gpu.json": data})
    assert md.startswith("**Toy grid** (20 evaluation trials per run")
    assert "| a | 3 | 0.60 [0.35, 0.85], sd 0.10 | 0.50 [0.30, 0.70] · " in md
    assert "Source: `benchmarks/results/grid_toy_gpu.json` · uavjax abc1234" in md
