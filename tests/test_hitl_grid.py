"""benchmarks/hitl_grid.py: the filled arms template, convergence read from synthetic
run logs against hand-found episodes, and the paired differences on weighted ASS and
episodes against hand computations. No training: the runs are files written here."""

import json
import math
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
import hitl_grid as hg  # noqa: E402
import learn_grid as lg  # noqa: E402

from uavjax.config import ConfigError  # noqa: E402

T975_4 = 2.776445  # t(0.975, 4 df)


def _values(tmp_path):
    return {"scene": "urban", "algo": "td3", "config": "configs/fast_cpu.yaml",
            "classifier": str(tmp_path / "c1"), "classifier_nobearing": str(tmp_path / "c2")}


def test_template_fills_into_two_grids(tmp_path):
    full, base = hg.write_grids(tmp_path / "runs", _values(tmp_path))
    g, b = lg.load_grid(full), lg.load_grid(base)
    assert g.name == "hitl_urban_td3" and len(g.seeds) >= 5 and g.reference == "plain"
    assert "{" not in full.read_text() and "{" not in base.read_text()
    base_names = {a.name for a in b.arms}
    assert {"plain", "plain_bearing", "expert", "expert_alt"} <= base_names
    assert not any("classifier:" in f for a in b.arms for f in a.train)
    clf = {a.name: a.train for a in g.arms}["clf_nobearing"]
    assert f"classifier:{tmp_path / 'c2'}" in clf and "--algo" in clf
    assert all(r in base_names and ref in base_names for r, ref in b.comparisons)
    # every -H arm is compared with the plain arm with the bearing reading or with plain
    hitl = [a.name for a in g.arms if a.name not in ("plain", "plain_bearing")]
    pairs = g.pairs()
    assert all((h, "plain") in pairs for h in hitl)
    assert ("clf", "plain_bearing") in pairs and ("plain_bearing", "plain") in pairs
    small = hg.restrict(g, ["clf", "plain_bearing"])
    assert [a.name for a in small.arms] == ["plain", "plain_bearing", "clf"]
    assert set(small.pairs()) == {("plain_bearing", "plain"), ("clf", "plain"),
                                  ("clf", "plain_bearing")}
    assert hg.restrict(g, None, [0, 2]).seeds == (0, 2)
    with pytest.raises(ConfigError, match="classifier_nobearing"):
        hg.fill(hg.TEMPLATE.read_text(), {k: v for k, v in _values(tmp_path).items()
                                          if k != "classifier_nobearing"})


def _write_logs(run_dir, ma, val):
    """episodes.csv with ma-reward ``ma`` per episode; metrics.jsonl with validation
    ``(episodes, sr)`` pairs (and a chunk line without validation)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    lines = ["episode,chunk,env_steps,return,ma_reward,length,outcome"]
    lines += [f"{i + 1},0,{10 * i},0.0,{m},10,success" for i, m in enumerate(ma)]
    (run_dir / "episodes.csv").write_text("\n".join(lines) + "\n")
    metrics = [{"chunk": 0, "episodes": 1, "ma_reward": 0.0}]
    metrics += [{"chunk": i, "episodes": e, "val/sr": s} for i, (e, s) in enumerate(val)]
    (run_dir / "metrics.jsonl").write_text(
        "".join(json.dumps(m) + "\n" for m in metrics) + '{"truncated')


def test_convergence_from_the_logs(tmp_path):
    run = tmp_path / "r"
    _write_logs(run, [-5.0, 3.0, 11.0, 9.0, 26.0, 30.0], [(2, 0.5), (4, 0.85), (6, 0.9)])
    got = hg.run_convergence(run, [10.0, 25.0, 45.0], 0.8)
    assert got == {"ma_10": 3.0, "ma_25": 5.0, "ma_45": None, "val_sr": 4.0,
                   "episodes": 6.0}
    assert hg.run_convergence(tmp_path / "missing", [10.0], 0.8) == {
        "ma_10": None, "val_sr": None, "episodes": None}


def _eval(sr, ass):
    return {"trials": 20, "sr": sr, "weighted_ass": ass, "mean_steps": 100.0,
            "mean_distance": 300.0,
            "collision_rate": 1 - sr, "out_of_range_rate": 0.0, "timeout_rate": 0.0}


def test_summary_pairs_weighted_ass_and_episodes_by_seed(tmp_path):
    runs = tmp_path / "runs"
    full, _ = hg.write_grids(runs, _values(tmp_path))
    grid = lg.load_grid(full)
    # plain and clf over 5 seeds; clf − plain on weighted ASS: −10, −12, −8, −10, −10
    # (mean −10, sample sd √2 ≈ 1.414); on episodes to SR 0.8: −100 ×5 but seed 4 of
    # clf never gets there (4 pairs, all −100: a zero-width interval)
    for s in range(5):
        d_ass = [-10.0, -12.0, -8.0, -10.0, -10.0][s]
        for arm, sr, ass, val in (("plain", 0.6, 200.0, [(300 + s, 0.85)]),
                                  ("clf", 0.7, 200.0 + d_ass,
                                   [(200 + s, 0.9)] if s < 4 else [(200, 0.5)])):
            rd = runs / arm / f"s{s}"
            _write_logs(rd, [0.0, 12.0], val)
            (rd / "eval.json").write_text(json.dumps(_eval(sr, ass)))
    data = hg.hitl_summary(grid, runs, [10.0], 0.8, {"scene": "urban"})
    c = next(c for c in data["comparisons"] if (c["row"], c["reference"])
             == ("clf", "plain"))
    wa = c["weighted_ass"]
    half = math.sqrt(2.0) * T975_4 / math.sqrt(5)
    assert wa["difference"] == pytest.approx(-10.0)
    assert (wa["low"], wa["high"]) == (pytest.approx(-10 - half, abs=1e-5),
                                       pytest.approx(-10 + half, abs=1e-5))
    assert wa["verdict"] == "better"  # fewer steps, interval below 0
    assert c["sr"]["difference"] == pytest.approx(0.1)
    conv = data["convergence"]
    row = conv["rows"]["clf"]["val_sr"]
    assert (row["reached"], row["runs"]) == (4, 5)
    assert row["mean"] == pytest.approx(201.5)
    cc = next(x for x in conv["comparisons"] if (x["row"], x["reference"])
              == ("clf", "plain"))
    assert cc["val_sr"]["seeds"] == ["0", "1", "2", "3"]
    assert cc["val_sr"]["difference"] == pytest.approx(-100.0)
    assert conv["rows"]["clf"]["ma_10"]["mean"] == pytest.approx(2.0)
    assert "episode 200" in data["paper_convergence"]  # the urban statement
    md = hg.markdown(data)
    assert "ΔSR" in md and "validation SR ≥ 0.8" in md and "(4/5)" in md
    assert "The paper (fig. 7)" in md


def test_bad_flags_are_one_line_errors(tmp_path, capsys):
    assert hg.main(["--levels", "a,b", "--runs", str(tmp_path / "r")]) == 2
    assert hg.main(["--val-sr", "1.5", "--runs", str(tmp_path / "r")]) == 2
    assert hg.main(["--config", "nope.yaml", "--runs", str(tmp_path / "r")]) == 2
    assert hg.main(["--arms", "plain,nope", "--runs", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(e.startswith("error: ") for e in err)
    assert "nope" in err[-1]
    assert yaml.safe_load((tmp_path / "r" / "arms.yaml").read_text())["name"] == (
        "hitl_urban_td3")
