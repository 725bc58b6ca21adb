"""The reproduce pipeline: flags and overrides, budgets, the merged dataset, tables from
stage records, what a rerun redoes; end to end (slow): the whole study at a tiny budget
on the urban scene, with a person's label file, then a rerun that skips every stage."""

import csv
import datetime
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
import yaml
from test_train import check_trial_records

from uavjax.cli import reproduce as reproduce_cli
from uavjax.config import ConfigError
from uavjax.dataset import merge_datasets
from uavjax.study import actions, graph, runner, settings, tables
from uavjax.study.graph import Study
from uavjax.study.models import MODELS
from uavjax.study.settings import Settings

PNG = b"\x89PNG\r\n\x1a\n"


def run_main(argv, capsys):
    code = reproduce_cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv, needle", [
    (["--scene", "moon"], "--scene: 'moon' is not one of"),
    (["--scene", "urban,urban"], "names a scene twice"),
    (["--budget", "0"], "--budget: must be > 0"),
    (["--seeds", "0"], "--seeds: must be >= 1"),
    (["--trials", "0"], "--trials: must be >= 1"),
    (["--num-envs", "0"], "--num-envs: must be >= 1"),
    (["--jobs", "0"], "--jobs: must be >= 1"),
    (["--collect-from", "ppo"], "argument --collect-from: invalid choice"),
    (["--labels", "/no/such/file"], "--labels: no such file"),
    (["--config", "/no/such.yaml"], "--config: no such file"),
    (["train.seed=3"], "train.seed is set by the study; use --seeds"),
    (["train.total_episodes=3"], "use --budget"),
    (["env.obs=depth"], "env.obs is set by the study"),
    (["bogus=1"], "the key must start with one of"),
    (["agent.bogus=1"], "agent.bogus: unknown key"),
    (["collect.bogus=1"], "collect.bogus: unknown key"),
    (["collect.noise=5"], "collect.noise: must be <= 1.0"),
    (["classifier.steps=0"], "classifier.steps: must be >= 1"),
    (["label.rule=maybe"], "label.rule: 'maybe' is not one of last, any"),
    (["label.colour=red"], "label.colour: unknown key"),
])
def test_bad_input_is_one_line_exit_2(argv, needle, tmp_path, capsys):
    code, out, err = run_main([*argv, "--out", str(tmp_path / "r"), "--dry-run"], capsys)
    assert code == 2, err
    lines = [ln for ln in err.strip().splitlines() if "warp" not in ln]
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], err
    assert not (tmp_path / "r").exists()


def test_budget_scales_episodes_and_groups():
    assert Settings(scenes=("urban",)).episodes == 1500
    assert Settings(scenes=("urban",)).groups == 2000
    s = Settings(scenes=("urban",), budget=0.05)
    assert (s.episodes, s.groups) == (75, 100)
    tiny = Settings(scenes=("urban",), budget=1e-4)
    assert (tiny.episodes, tiny.groups) == (settings.MIN_EPISODES, settings.MIN_GROUPS)
    assert Settings(scenes=("urban",), collect={"groups": 7}).groups == 7
    # Collection stops after a budget of env steps that follows the groups.
    c = settings.collect_config(tiny, 10, 0)
    assert c.max_env_steps == 10_000 and c.groups == 10
    assert settings.collect_config(s, 1000, 0).max_env_steps == 500_000


def test_budget_scales_the_warmup(tmp_path):
    def warmups(settings):
        argv = Study(settings).train_argv("urban", 0, MODELS[0], paths=False)
        return [a for a in argv if a.startswith("train.warmup_steps=")]

    assert warmups(Settings(scenes=("urban",), out=tmp_path)) == []
    assert warmups(Settings(scenes=("urban",), out=tmp_path, budget=0.2)) == [
        "train.warmup_steps=1000"]
    assert warmups(Settings(scenes=("urban",), out=tmp_path, budget=1e-3)) == [
        "train.warmup_steps=512"]
    # An override comes later on the command line, and the last value of a key wins.
    got = warmups(Settings(scenes=("urban",), out=tmp_path, budget=0.2,
                           train_overrides=("train.warmup_steps=64",)))
    assert got[-1] == "train.warmup_steps=64"


def test_split_overrides():
    train, own = settings.split_overrides(
        ["train.warmup_steps=10", "td3.batch_size=64", "collect.num_envs=8",
         "classifier.hidden=[16]", "label.lookahead=60"])
    assert train == ["train.warmup_steps=10", "td3.batch_size=64"]
    assert own == {"collect": {"num_envs": 8}, "classifier": {"hidden": [16]},
                   "label": {"lookahead": 60}}
    with pytest.raises(ConfigError, match="expected collect.FIELD=VALUE"):
        settings.split_overrides(["collect.a.b=1"])
    with pytest.raises(ConfigError, match="use --trials"):
        settings.split_overrides(["train.eval_trials=5"])


def test_plan_covers_the_timeline(tmp_path, capsys):
    s = Settings(scenes=("urban", "forest"), seeds=2, out=tmp_path)
    study = Study(s)
    ids = [st.id for st in study.stages]
    per_seed = 3 * 2 + 3 + 2 * 2  # baselines (train + eval), collect/label/clf, -H
    assert len(ids) == 2 * (2 + 2 * per_seed) and len(set(ids)) == len(ids)
    # Every dependency comes earlier in the plan.
    seen = set()
    for st in study.stages:
        assert set(st.deps) <= seen, st.id
        seen.add(st.id)
    h = study.by_id["forest/s1/train_td3_h_depth"]
    assert set(h.deps) == {"forest/encoder", "forest/s1/classifier"}
    assert study.by_id["urban/s0/collect"].deps == (
        "urban/s0/train_ddpg_depth", "urban/s0/train_td3_depth")
    only = Study(Settings(scenes=("urban",), out=tmp_path, collect_from="td3",
                          stop_after="collect"))
    assert only.by_id["urban/s0/collect"].deps == ("urban/s0/train_td3_depth",)
    assert {st.kind for st in only.selected()} == {"picture", "encoder", "train",
                                                   "evaluate", "collect"}
    code, out, _ = run_main(["--scene", "all", "--seeds", "2", "--budget", "0.1",
                             "--out", str(tmp_path / "x"), "--dry-run"], capsys)
    assert code == 0 and "150 episodes per model" in out and "200 groups" in out
    assert out.count("[run   ]") == 12  # pictures, encoders, DDPG (distance sensor)
    assert "python -m uavjax.train --scene rural --algo td3 --obs depth --seed 1" in out
    assert not (tmp_path / "x").exists()


def _fake_record(study, stage_id, result, run_id="r"):
    d = study.dir(stage_id)
    d.mkdir(parents=True, exist_ok=True)
    st = study.by_id[stage_id]
    rec = {"fingerprint": study.fingerprint(st), "inputs": {}, "run_id": run_id,
           "wall_s": 1.0, "result": result}
    (d / graph.DONE_FILE).write_text(json.dumps(rec))


def test_tables_from_stage_records(tmp_path):
    s = Settings(scenes=("rural",), seeds=2, out=tmp_path, budget=0.5)
    study = Study(s)
    srs = {"ddpg_sensors": (0.4, 0.6), "ddpg_depth": (0.5, 0.5), "td3_depth": (0.6, 0.8),
           "ddpg_h_depth": (0.7, 0.7), "td3_h_depth": (0.9, 0.7)}
    for m in MODELS:
        for seed in (0, 1):
            sr = srs[m.key][seed]
            _fake_record(study, f"rural/s{seed}/eval_{m.key}", {
                "trials": 100, "sr": sr, "mean_distance": 150.0,
                "weighted_ass": None if m.key == "ddpg_sensors" and seed else 100.0 + seed,
                "mean_steps_success": 90.0, "mean_steps": 50.0,
                "collision_rate": 1 - sr, "out_of_range_rate": 0.0, "timeout_rate": 0.0,
                "mean_return": 1.0})
    res = tables.scene_results(study, "rural")
    td3h = res["models"]["td3_h_depth"]["row"]
    assert td3h["sr"]["mean"] == pytest.approx(0.8)
    assert td3h["sr"]["sd"] == pytest.approx(np.std([0.9, 0.7], ddof=1))
    ref = scipy.stats.t.interval(0.95, 1, loc=0.8, scale=scipy.stats.sem([0.9, 0.7]))
    assert (td3h["sr"]["low"], td3h["sr"]["high"]) == pytest.approx(ref)
    assert res["models"]["ddpg_sensors"]["row"]["weighted_ass"]["n"] == 1
    # Two seeds: the differences and their intervals, but no claim either way.
    c = res["comparisons"]["td3_h_depth_vs_td3_depth"]
    d = np.array([0.9, 0.7]) - np.array([0.6, 0.8])
    assert c["paired"] and c["difference"] == pytest.approx(d.mean())
    assert (c["low"], c["high"]) == pytest.approx(
        scipy.stats.t.interval(0.95, 1, loc=d.mean(), scale=scipy.stats.sem(d)))
    assert c["verdict"] == "no significant difference"
    assert c["claim"] == "no claim (2 seeds < 5)"
    best = res["comparisons"]["td3_h_depth_vs_paper_best"]
    assert best["difference"] == pytest.approx(0.8 - 0.65)
    assert best["claim"] == "no claim (2 seeds < 5)"
    md = tables.table_markdown("rural", res, s)
    assert "(paper table 2)" in md and "750 training episodes" in md
    row = next(x for x in md.splitlines() if x.startswith("| TD3-H (depth) |")).split(" | ")
    assert row[1] == f"0.80 [{ref[0]:.2f}, {ref[1]:.2f}], sd 0.14"
    assert row[2] == "0.90 / 0.70" and row[5:7] == ["0.62", "218.32"]
    assert "- TD3-H (depth) − TD3 (depth), SR: +0.10" in md
    assert "no claim (2 seeds < 5)" in md
    rows = list(csv.DictReader(tables.table_csv("rural", res).splitlines()))
    assert [r["model"] for r in rows] == [m.label for m in MODELS]
    assert rows[0]["sr_per_seed"] == "0.4000;0.6000" and rows[0]["paper_sr"] == "0.39"
    assert float(rows[4]["sr_low"]) == pytest.approx(ref[0], abs=1e-4)


def _fake_dataset(path, groups, seed):
    from test_label import fake_dataset

    return fake_dataset(path, groups=groups, seed=seed)


def test_merge_datasets_keeps_episodes_apart(tmp_path):
    from uavjax.dataset import load_dataset

    a = _fake_dataset(tmp_path / "a", 6, 0)
    b = _fake_dataset(tmp_path / "b", 8, 1)
    out = merge_datasets([a, b], tmp_path / "m", seed=0, labels=["x", "y"])
    m = load_dataset(out)
    assert m.num_groups == 14 and m.id not in (a.id, b.id)
    src = m.arrays["source"]
    assert (src == 0).sum() == 6 and (src == 1).sum() == 8
    # Episodes of the two parts never share a number; groups keep their features.
    assert not set(m.arrays["episode"][src == 0]) & set(m.arrays["episode"][src == 1])
    for i in np.flatnonzero(src == 1):
        j = np.flatnonzero((b.arrays["features"] == m.arrays["features"][i]).all(
            axis=(1, 2)))
        assert len(j) == 1 and m.arrays["step"][i] == b.arrays["step"][j[0]]
    assert [x["groups"] for x in m.meta["sources"]] == [6, 8]
    other = _fake_dataset(tmp_path / "c", 4, 2)
    other.meta["feature_size"] = 99
    with pytest.raises(ConfigError, match="differ in feature_size"):
        merge_datasets([a, other], tmp_path / "n", seed=0, labels=["x", "y"])


# --------------------------------------------------------------------------- end to end

# One baseline flown for the groups (the merge of two is tested above): a compilation
# less.
TINY = ["--scene", "urban", "--budget", "0.001", "--trials", "2", "--num-envs", "8",
        "--progress-every", "5", "--collect-from", "td3",
        "train.chunk_iters=10", "train.warmup_steps=80", "train.checkpoint_every=1",
        "train.buffer_capacity=4000", "train.updates_per_iter=2", "agent.batch_size=32",
        "agent.actor_hidden=[16,16]", "agent.critic_hidden=[16,16]", "env.max_steps=40",
        "env.sensors.depth_width=16", "env.sensors.depth_height=16",
        "collect.num_envs=8", "collect.chunk_steps=40", "collect.max_env_steps=1600",
        "classifier.steps=50", "classifier.hidden=[16]"]


@pytest.fixture(scope="module")
def encoder16(tmp_path_factory):
    """A random, saved 16 × 16 encoder (no pre-training), as in test_encoder."""
    import jax
    import jax.numpy as jnp

    from uavjax.encoder import Encoder, encoder_config, save_encoder

    cfg = encoder_config()
    rng = np.random.default_rng(0)
    shapes = jax.eval_shape(Encoder(cfg).init, jax.random.key(0),
                            jnp.zeros((16, 16)))["params"]

    def draw(s):
        fan_in = int(np.prod(s.shape[:-1])) if len(s.shape) > 1 else 1
        return jnp.asarray(rng.normal(size=s.shape) / np.sqrt(fan_in), s.dtype)

    path = tmp_path_factory.mktemp("enc") / "e16"
    save_encoder(path, jax.tree.map(draw, shapes), jnp.linspace(1.0, 3.0, cfg.features),
                 cfg, {"height": 16, "width": 16})
    return path


def _done_ids(out):
    return {str(p.parent.relative_to(out / "stages")): json.loads(p.read_text())["run_id"]
            for p in (out / "stages").rglob(graph.DONE_FILE)}


@pytest.mark.slow
def test_whole_study_tiny_then_rerun_skips(tmp_path, encoder16, capsys):
    from uavjax.dataset import load_dataset
    from uavjax.label import write_labels_file

    out = tmp_path / "results"
    args = [*TINY, "--out", str(out), f"encoder.path={encoder16}"]

    # 1. Up to the collection, so a person could label the groups; 3 stages at once,
    # each in a process of its own.
    code, text, err = run_main([*args, "--stop-after", "collect", "--jobs", "3"], capsys)
    assert code == 0, err
    assert "0 of 9 stages already done; 9 to run" in text and "up to 3 at once" in text
    assert "stage 9/15: collect 20 groups urban s0: done" in text
    done = _done_ids(out)
    assert len(done) == 9 and "urban/s0/label" not in done
    # The three trainings (no input but the encoder) overlapped in time.
    spans = []
    for key in ("ddpg_sensors", "ddpg_depth", "td3_depth"):
        rec = json.loads((out / f"stages/urban/s0/train_{key}" / graph.STAGE_FILE
                          ).read_text())["attempts"][-1]
        start = datetime.datetime.strptime(rec["started"], "%Y-%m-%dT%H:%M:%S%z")
        spans.append((start.timestamp(), start.timestamp() + rec["wall_s"]))
    assert max(a for a, _ in spans) < min(b for _, b in spans), spans
    assert json.loads((out / "study.json").read_text())["jobs_this_invocation"] == 3
    log = (out / "stages/urban/s0/train_td3_depth" / graph.LOG_FILE).read_text()
    assert "python -m uavjax.train" in log and "evaluation (2 trials)" in log
    ds = load_dataset(out / "stages/urban/s0/collect/dataset")
    assert ds.num_groups == 20 and ds.meta["algo"] == "td3"

    # 2. A person's labels for that dataset (here: alternating), then the rest.
    labels = write_labels_file(tmp_path / "mine.jsonl", ds, {
        g: ("avoidance" if g % 2 else "normal") for g in range(ds.num_groups)}, "test")
    code, text, err = run_main([*args, "--labels", str(labels), "--jobs", "2"], capsys)
    assert code == 0, err
    assert "9 of 15 stages already done; 6 to run" in text
    assert "stage 15/15: evaluate TD3-H (depth) urban s0: done" in text
    assert "| TD3-H (depth) |" in text  # the tables are printed at the end
    done2 = _done_ids(out)
    assert len(done2) == 15 and all(done2[k] == v for k, v in done.items())
    lab = json.loads((out / "stages/urban/s0/label" / graph.DONE_FILE).read_text())
    assert lab["result"]["source"] == f"file:{labels.resolve()}"
    assert lab["result"]["avoidance"] == 10

    # Every output exists and parses.
    md = (out / "table_urban.md").read_text()
    rows = [ln for ln in md.splitlines() if ln.startswith("| ")]
    assert rows[0] == ("| Model | SR ↑ [95 % Wilson] | Weighted-ASS ↓ | mean steps, successes"
                       " | paper SR | paper Weighted-ASS | collision |")
    assert [r.split(" | ")[0][2:] for r in rows[1:6]] == [m.label for m in MODELS]
    assert "| 0.94 | 238.44 |" in rows[5]
    assert "- TD3-H (depth) − TD3 (depth), SR: " in md and "no interval, no claim" in md
    table = list(csv.DictReader((out / "table_urban.csv").open()))
    assert [r["model"] for r in table] == [m.label for m in MODELS]
    for r in table:
        assert r["seeds"] == "1" and 0.0 <= float(r["sr_mean"]) <= 1.0
        assert float(r["collision_rate"]) + float(r["out_of_range_rate"]) + float(
            r["timeout_rate"]) + float(r["sr_mean"]) == pytest.approx(1.0)
    for name in ("ma_reward_urban.png", "trajectories_urban.png", "scene_urban.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    study = json.loads((out / "study.json").read_text())
    assert study["stages_done"] == study["stages_total"] == 15
    assert study["settings"]["episodes"] == 8 and study["settings"]["trials"] == 2
    models = study["scenes"]["urban"]["models"]
    assert set(models) == {m.key for m in MODELS}
    assert models["td3_h_depth"]["seeds"]["0"]["trials"] == 2
    assert "heldout" in study["scenes"]["urban"]["hitl"]["0"]["classifier"]
    ver = json.loads((out / "versions.json").read_text())
    assert ver["jax"] and ver["device"]["platform"] == "cpu" and "uavjax_commit" in ver
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["study"]["budget"] == 0.001 and len(cfg["runs"]) == 5
    h_run = cfg["runs"]["urban/s0/train_td3_h_depth"]
    assert h_run["avoidance"].startswith("classifier:") and h_run["env"]["obs"] == "depth"
    assert h_run["train"]["total_episodes"] == 8
    trials = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    for m in MODELS:
        ev = json.loads((out / f"stages/urban/s0/eval_{m.key}/eval/evaluation.json"
                         ).read_text())
        assert ev["model"] == m.label and ev["trials"] == 2
        mine = [t for t in trials if t["model_key"] == m.key]
        check_trial_records(mine, ev, eval_seed=12345)
        assert {(t["scene"], t["run_seed"], t["model"]) for t in mine} == {
            ("urban", 0, m.label)}

    # 3. The same command again: nothing to do, the same records.
    code, text, err = run_main([*args, "--labels", str(labels)], capsys)
    assert code == 0, err
    assert "all 15 stages already done" in text and "stage 1/15" not in text
    assert _done_ids(out) == done2

    # What a rerun would redo: other trials → only the evaluations; no label file → the
    # labels (expert), the classifier and the -H models.
    code, text, _ = run_main([*args, "--labels", str(labels), "--trials", "3",
                              "--dry-run"], capsys)
    assert code == 0
    plan = [ln for ln in text.splitlines() if ln[:4].strip().rstrip(".").isdigit()]
    redo = [ln.split("] ", 1)[1] for ln in plan if "[redo" in ln]
    assert len(redo) == 5 and all(x.startswith("evaluate") for x in redo)
    code, text, _ = run_main([*args, "--dry-run"], capsys)
    assert "[redo  ] label urban s0 (its settings changed)" in text
    assert text.count("[done  ]") == 9 and text.count("[wait  ]") == 5
    # An interrupted training with the same settings resumes.
    study_obj = Study(reproduce_cli.parse_settings(
        reproduce_cli.build_parser().parse_intermixed_args([*args, "--labels", str(labels)])))
    rec = out / "stages/urban/s0/train_td3_h_depth" / graph.DONE_FILE
    saved = rec.read_bytes()
    rec.unlink()
    assert study_obj.status(study_obj.by_id["urban/s0/train_td3_h_depth"])[0] == "resume"
    rec.write_bytes(saved)

    # The expert labeller on the real dataset, as the label stage runs it.
    expert = Study(reproduce_cli.parse_settings(
        reproduce_cli.build_parser().parse_intermixed_args(args)))
    d = tmp_path / "expert_label"
    d.mkdir()
    res = actions.do_label(expert, expert.by_id["urban/s0/label"], d)
    from uavjax.label import ExpertRule

    assert res["source"] == f"expert:{ExpertRule().rule}"  # the library's default rule
    assert res["avoidance"] + res["normal"] == 20
    shutil.rmtree(d)


def test_progress_names_every_running_stage():
    """Off a terminal: a line at each start and end, and, while trainings run, one
    status line naming every running stage with how far its training is."""
    import io
    import time

    study = Study(Settings(scenes=("urban",), out=Path("/nonexistent")))
    a, b = study.by_id["urban/s0/train_ddpg_sensors"], study.by_id["urban/s0/collect"]
    stream = io.StringIO()
    prog = runner.Progress(len(study.stages), stream, every=0.5)
    prog.start(3, a, lambda: "7/1500 episodes")
    prog.start(9, b)
    time.sleep(2.5)
    prog.end(9, b, "done in 0:02")
    prog.end(3, a, "done in 0:03")
    lines = stream.getvalue().splitlines()
    assert lines[0] == "stage 3/15: train DDPG (distance sensor) urban s0 …"
    assert lines[1] == "stage 9/15: collect 2000 groups urban s0 …"
    status = [ln for ln in lines if ln.startswith("2 stages running: ")]
    assert status, lines
    assert ("3: train DDPG (distance sensor) urban s0 — 7/1500 episodes, 0:0" in status[0]
            and "; 9: collect 2000 groups urban s0 …" in status[0])
    ends = [ln for ln in lines if ": done in" in ln]
    assert ends[0].startswith("stage 9/15: collect 2000 groups urban s0: done in 0:02 [")
    assert ends[1].startswith("stage 3/15: train DDPG (distance sensor) urban s0: done")
    assert lines[-1] == ends[1]
    assert prog._thread is None  # the status thread stopped with the last stage


def test_stage_configs_are_what_the_train_command_makes(tmp_path):
    """A train stage runs the config ``python -m uavjax.train <its argv>`` would make
    (the argv is what ``--dry-run``, the stage log and the fingerprint show)."""
    from uavjax.cli import train as train_cli

    s = Settings(scenes=("urban",), out=tmp_path, budget=0.2, num_envs=8,
                 train_overrides=("agent.batch_size=64", "train.warmup_steps=300"))
    study = Study(s)
    enc = study.encoder_dir("urban")
    enc.mkdir(parents=True)
    (enc / "encoder.json").write_text("{}")  # the command checks it exists
    clf = study.classifier_dir("urban", 1)
    clf.mkdir(parents=True)
    (clf / "classifier.json").write_text(json.dumps({
        "format": "uavjax-classifier/1", "history": 5, "feature_size": 50,
        "config": {}, "feature_names": ["bearing_range"]}))
    for m in MODELS:
        argv = study.train_argv("urban", 1, m)
        want = train_cli.config_from_args(
            train_cli.build_parser().parse_intermixed_args(argv))
        got = settings.stage_run_config(s, "urban", m, 1, encoder=enc,
                                        classifier=clf if m.hitl else None)
        assert got == want, m.key
        assert got.train.warmup_steps == 300 and got.train.num_envs == 8
    with pytest.raises(ConfigError, match="both set train.num_envs"):
        settings.stage_run_config(Settings(scenes=("urban",), num_envs=8,
                                           train_overrides=("train.num_envs=4",)),
                                  "urban", MODELS[0])
