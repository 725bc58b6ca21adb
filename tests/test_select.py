"""Policy selection (train.select_every): the saved policy file, and a run that uses it."""

import json
import math

import numpy as np
import pytest
from test_train import TINY, main_error, read_jsonl

from uavjax.checkpoint import BEST_POLICY, load_policy, save_policy
from uavjax.cli import train
from uavjax.config import ConfigError
from uavjax.pipeline.evaluate_run import evaluate_run
from uavjax.training import run_config


def _params(rng, widths=(3, 5, 2)):
    return {"params": {f"Dense_{i}": {"kernel": rng.normal(size=(a, b)).astype(np.float32),
                                       "bias": rng.normal(size=b).astype(np.float32)}
                       for i, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True))}}


def test_policy_file_round_trip(tmp_path):
    want = _params(np.random.default_rng(0))
    info = {"chunk": 7, "sr": 0.5, "score": [0.5, -math.inf]}
    save_policy(tmp_path, want, info)
    got, got_info = load_policy(tmp_path, _params(np.random.default_rng(1)))
    assert got_info == info
    for layer in want["params"]:
        for k in ("kernel", "bias"):
            np.testing.assert_array_equal(np.asarray(got["params"][layer][k]),
                                          want["params"][layer][k])
    assert json.loads((tmp_path / "best_policy.json").read_text())["chunk"] == 7
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


def test_policy_file_errors_name_the_file(tmp_path):
    assert load_policy(tmp_path, _params(np.random.default_rng(0))) is None
    save_policy(tmp_path, _params(np.random.default_rng(0)), {"chunk": 1})
    with pytest.raises(ValueError, match="shapes do not match"):
        load_policy(tmp_path, _params(np.random.default_rng(0), widths=(3, 6, 2)))
    (tmp_path / BEST_POLICY).write_bytes(b"\x93not msgpack at all")
    with pytest.raises(ValueError, match=BEST_POLICY):
        load_policy(tmp_path, _params(np.random.default_rng(0)))


def test_select_seed_must_differ_from_eval_seed(tmp_path, capsys):
    with pytest.raises(ConfigError, match="select_seed: must differ"):
        run_config(overrides=["train.select_seed=12345"])
    run_config(overrides=["train.select_seed=12345", "train.select_every=0"])
    code, err = main_error(["train.select_seed=12345", "--run-dir", str(tmp_path / "r")],
                           capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("error: train.select_seed: must differ")


@pytest.fixture(scope="module")
def selected_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("sel") / "r"
    assert train.main([*TINY, "--total-episodes", "30", "train.select_every=1",
                       "--run-dir", str(d)]) == 0
    return d


def test_the_best_validated_chunk_is_kept(selected_run):
    d = selected_run
    lines = [m for m in read_jsonl(d / "metrics.jsonl") if "val/sr" in m]
    assert len(lines) >= 2  # every chunk after warm-up
    last_chunk = read_jsonl(d / "metrics.jsonl")[-1]["chunk"]
    # Best by (SR, −weighted ASS) over the online and the target actor of each
    # validation; on a tie the later chunk, and within a chunk the online actor.
    scores = {}
    for m in lines:
        assert "val/target_sr" in m  # train.select_target is on by default
        for rank, which in ((1, "online"), (0, "target")):
            pre = "val/" if which == "online" else "val/target_"
            scores[(m["chunk"], rank)] = (
                m[f"{pre}sr"], -(m[f"{pre}weighted_ass"] or math.inf))
    want_chunk, want_rank = max(sorted(scores), key=lambda k: (scores[k], k))
    want_actor = "online" if want_rank else "target"
    info = json.loads((d / "best_policy.json").read_text())
    assert (info["chunk"], info["actor"]) == (want_chunk, want_actor)
    assert info["sr"] == scores[(want_chunk, want_rank)][0]
    assert lines[-1]["val/best_chunk"] == want_chunk or last_chunk not in {
        c for c, _ in scores}
    ev = json.loads((d / "eval.json").read_text())
    if (want_chunk, want_actor) == (last_chunk, "online"):
        assert ev["policy"] == "last" or ev["policy"]["chunk"] == want_chunk
    else:
        assert (ev["policy"]["chunk"], ev["policy"]["actor"]) == (want_chunk, want_actor)
        assert ev["policy"]["validation_sr"] == info["sr"]
    assert set(ev["last_policy"]) >= {"sr", "weighted_ass", "collision_rate"}


def test_evaluate_flies_the_selected_policy(selected_run, tmp_path):
    d = selected_run
    info = json.loads((d / "best_policy.json").read_text())
    ev = json.loads((d / "eval.json").read_text())
    # The saved parameters are the validated ones: the validation trials again.
    val = evaluate_run(d, 4, seed=54321, out=tmp_path / "v")
    assert val["policy"] == "selected" and val["policy_chunk"] == info["chunk"]
    assert val["policy_actor"] == info["actor"]
    assert val["sr"] == info["sr"]
    assert val["weighted_ass"] == pytest.approx(info["weighted_ass"]) or (
        info["weighted_ass"] is None and val["weighted_ass"] is None)
    # On the evaluation seed: the training's final numbers, selected and last.
    sel = evaluate_run(d, 4, out=tmp_path / "s")
    assert sel["sr"] == ev["sr"]
    last = evaluate_run(d, 4, out=tmp_path / "l", last=True)
    assert last["policy"] == "last" and last["sr"] == ev["last_policy"]["sr"]


def test_resume_drops_a_policy_saved_after_the_checkpoint(selected_run, tmp_path):
    import shutil

    d = tmp_path / "r"
    shutil.copytree(selected_run, d)
    saved, _ = load_policy(selected_run, _like(selected_run))
    save_policy(d, saved, {"chunk": 10_000, "episodes": 0, "env_steps": 0,
                           "score": [1.0, 0.0], "sr": 1.0, "weighted_ass": 1.0})
    assert train.main(["--resume", "--run-dir", str(d), "--no-progress",
                       "--total-episodes", "40"]) == 0
    info = json.loads((d / "best_policy.json").read_text())
    assert info["chunk"] <= read_jsonl(d / "metrics.jsonl")[-1]["chunk"]


def _like(run_dir):
    from uavjax.pipeline.runs import load_run

    return load_run(run_dir).params


@pytest.mark.slow
def test_select_trials_and_select_from(selected_run, tmp_path):
    """``train.select_trials``: the validations fly that many trials (the evaluation
    keeps ``eval_trials``); ``train.select_from``: none before that many env steps.
    Off (0, the defaults): ``eval_trials`` trials, from the first learning chunk."""
    assert json.loads((selected_run / "best_policy.json").read_text())[
        "validation_trials"] == 4
    d = tmp_path / "r"
    assert train.main([*TINY, "--total-episodes", "30", "train.select_every=1",
                       "train.select_trials=8", "train.select_from=240",
                       "--run-dir", str(d)]) == 0
    lines = read_jsonl(d / "metrics.jsonl")
    # 80 env steps a chunk, learning from the first: validations from chunk 3 on.
    assert [m["chunk"] for m in lines if "val/sr" in m] == [
        m["chunk"] for m in lines if m["env_steps"] >= 240]
    assert len(lines) >= 4
    info = json.loads((d / "best_policy.json").read_text())
    assert info["validation_trials"] == 8 and info["env_steps"] >= 240
    # The saved parameters flown again on the two sets of 4 validation trials (seeds
    # 54321 and 54322) give the SR it was saved with.
    a = evaluate_run(d, 4, seed=54321, out=tmp_path / "a")
    b = evaluate_run(d, 4, seed=54322, out=tmp_path / "b")
    assert a["policy_chunk"] == info["chunk"]
    assert (a["successes"] + b["successes"]) / 8 == info["sr"]
    assert json.loads((d / "eval.json").read_text())["trials"] == 4
    with pytest.raises(ConfigError, match="select_trials: 6 is not a multiple"):
        run_config(overrides=["train.select_trials=6", "train.eval_trials=4"])
    with pytest.raises(ConfigError, match="must not include eval_seed"):
        run_config(overrides=["train.select_trials=300", "train.select_seed=12344"])
