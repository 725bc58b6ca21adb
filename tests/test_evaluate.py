"""uavjax.evaluate: the CLI on a tiny trained run, and its one-line errors on bad input."""

import contextlib
import io
import json
import struct

import jax
import numpy as np
import pytest
import yaml
from test_train import check_trial_records

import uavjax.evaluation
from uavjax.cli import evaluate
from uavjax.pipeline import evaluate_run
from uavjax.pipeline.runs import model_label
from uavjax.training import config_to_yaml_dict, run_config

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TINY = [
    "--num-envs", "16", "--total-episodes", "20", "--no-progress",
    "train.chunk_iters=10", "train.warmup_steps=500", "train.eval_trials=10",
    "agent.actor_hidden=[32,32]", "agent.critic_hidden=[32,32]",
]  # fmt: skip


def _files(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    return lines[0]


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """A run dir from the tiny train command (in-process): config, logs, checkpoints."""
    from uavjax.cli import train

    run_dir = tmp_path_factory.mktemp("evalrun") / "run"
    assert train.main([*TINY, "--run-dir", str(run_dir)]) == 0
    return run_dir


@pytest.fixture(scope="module")
def evaluated(trained_run, tmp_path_factory):
    """``(exit code, out dir, stdout)`` of one evaluation of the tiny run, 8 trials."""
    out = tmp_path_factory.mktemp("evalout") / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = evaluate.main([str(trained_run), "--trials", "8", "--out", str(out)])
    return code, out, buf.getvalue()


@pytest.mark.slow
def test_writes_all_four_files(evaluated, trained_run):
    code, out, _ = evaluated
    assert code == 0
    assert _files(out) == sorted(evaluate_run.OUTPUT_FILES.values())
    # --out leaves the run dir as it was (no evaluation files there).
    assert not any((trained_run / n).exists() for n in evaluate_run.OUTPUT_FILES.values())


@pytest.mark.slow
def test_json_metrics(evaluated):
    _, out, _ = evaluated
    r = json.loads((out / "evaluation.json").read_text())
    assert r["trials"] == 8 and 0.0 <= r["sr"] <= 1.0
    rates = r["sr"] + r["collision_rate"] + r["out_of_range_rate"] + r["timeout_rate"]
    assert rates == pytest.approx(1.0)
    assert (r["weighted_ass"] is None) == (r["sr"] == 0.0)
    assert (r["algo"], r["scene"], r["obs"], r["avoidance"]) == (
        "td3", "urban", "sensors", "none",
    )  # fmt: skip
    assert r["model"] == "TD3 (distance sensor)"
    assert r["seed"] == 12345  # the config's train.eval_seed
    assert r["checkpoint_chunk"] >= 1 and r["episodes"] >= 20 and r["env_steps"] > 0
    records = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    check_trial_records(records, r, eval_seed=12345)
    assert {x["model"] for x in records} == {"TD3 (distance sensor)"}
    cols = evaluate_run.read_trial_records(out / "trials.jsonl")
    again = uavjax.evaluation.summarize_records(cols)
    for key in ("sr", "weighted_ass", "mean_steps", "collision_rate", "timeout_rate"):
        assert again[key] == pytest.approx(r[key]), key


@pytest.mark.slow
def test_pngs_are_valid(evaluated):
    _, out, _ = evaluated
    for name in ("reward_curve.png", "trajectories.png"):
        w, h = _png_size(out / name)
        assert w >= 600 and h >= 400
        assert (out / name).stat().st_size > 15_000


@pytest.mark.slow
def test_markdown_and_summary(evaluated):
    _, out, stdout = evaluated
    md = (out / "evaluation.md").read_text().splitlines()
    assert md[0] == "| Model | SR ↑ | Weighted-ASS ↓ |"
    assert md[2].startswith("| TD3 (distance sensor) |")
    assert any(ln.startswith("| Model | Mean steps |") for ln in md)
    lines = stdout.strip().splitlines()
    assert lines[-1] == md[2]
    assert "TD3 (distance sensor) on urban" in lines[-2] and "SR " in lines[-2]


@pytest.mark.slow
def test_failure_while_writing_leaves_nothing(trained_run, tmp_path, monkeypatch):
    import uavjax.evaluation
    import uavjax.plots

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    def fake_policy_eval(env, act, params, trials, seed):  # skip the rollout's compile
        roll = {
            "positions": np.zeros((3, trials, 3)),
            "outcome": np.zeros(trials, int),
            "steps": np.ones(trials, int),
            "distance": np.ones(trials),
            "target": np.ones((trials, 3)),
            "episode_return": np.zeros(trials),
        }
        m = uavjax.evaluation.summarize(
            roll["outcome"], roll["steps"], roll["distance"]
        )
        return {**m, "mean_return": 0.0}, roll

    monkeypatch.setattr(uavjax.evaluation, "evaluate_policy", fake_policy_eval)
    monkeypatch.setattr(uavjax.plots, "plot_trajectories", boom)
    before = _files(trained_run)
    out = tmp_path / "fresh"
    with pytest.raises(RuntimeError, match="disk full"):
        evaluate_run.evaluate_run(trained_run, trials=2, out=out)
    assert not out.exists()
    with pytest.raises(RuntimeError, match="disk full"):
        evaluate_run.evaluate_run(trained_run, trials=2)  # into the run dir itself
    assert _files(trained_run) == before


def test_model_labels():
    assert model_label("td3", "sensors", "none") == "TD3 (distance sensor)"
    assert model_label("ddpg", "depth", "none") == "DDPG (depth)"
    assert model_label("td3", "depth", "expert") == "TD3-H (depth)"
    row = evaluate_run.markdown_row(
        {"model": "DDPG-H (distance sensor)", "sr": 0.875, "weighted_ass": 123.456}
    )
    assert row == "| DDPG-H (distance sensor) | 0.88 | 123.5 |"
    assert evaluate_run.markdown_row({"model": "X", "sr": 0.0, "weighted_ass": None}) == (
        "| X | 0.00 | – |"
    )


def test_reward_curve_tolerates_a_torn_last_line(tmp_path):
    p = tmp_path / "episodes.csv"
    p.write_text(
        "episode,chunk,env_steps,return,ma_reward,length,outcome\n"
        "1,1,16,-3.0,-3.0,5,collision\n2,1,32,-1.0,-2.9,9,timeout\n3,1,4"
    )
    ep, ma = evaluate_run.read_reward_curve(p)
    assert ep.tolist() == [1.0, 2.0] and ma.tolist() == [-3.0, -2.9]
    ep, ma = evaluate_run.read_reward_curve(tmp_path / "missing.csv")
    assert ep.size == 0 and ma.size == 0


# ------------------------------------------------------------------------ bad input


@pytest.fixture
def config_only(tmp_path):
    """A run dir with a valid config.yaml but no checkpoint."""
    run = tmp_path / "run"
    run.mkdir()
    cfg = run_config(
        overrides=["agent.actor_hidden=[8]", "agent.critic_hidden=[8]"], num_envs=2
    )
    (run / "config.yaml").write_text(yaml.safe_dump(config_to_yaml_dict(cfg)))
    return run


def _bad(tmp_path, capsys, argv, *watch):
    """Runs the CLI, expects exit 2 with one error line and no file change."""
    before = {w: _files(w) if w.exists() else None for w in watch}
    code = evaluate.main([str(a) for a in argv])
    captured = capsys.readouterr()
    line = _one_error_line(captured.err)
    assert code == evaluate.EXIT_BAD_INPUT
    assert "evaluation" not in captured.out
    for w in watch:
        assert (_files(w) if w.exists() else None) == before[w], w
    return line


def test_missing_run_dir(tmp_path, capsys):
    line = _bad(
        tmp_path, capsys, [tmp_path / "nope", "--out", tmp_path / "o"], tmp_path
    )
    assert "no such run directory" in line


def test_no_config(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    line = _bad(tmp_path, capsys, [tmp_path / "run"], tmp_path)
    assert "no config.yaml" in line


@pytest.mark.parametrize(
    "text, words",
    [
        ("train: [1, 2\nagent: {", "invalid YAML"),
        ("train:\n  bogus_key: 3\n", "train.bogus_key: unknown key"),
        ("train:\n  num_envs: -4\n", "train.num_envs: must be >= 1"),
        ("- just\n- a list\n", "expected a mapping"),
        (b"\xff\xfe\x00binary", "cannot read"),
    ],
)
def test_corrupt_config(tmp_path, capsys, text, words):
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoints").mkdir()
    path = run / "config.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    line = _bad(tmp_path, capsys, [run], tmp_path)
    assert words in line and "config.yaml" in line


def test_no_checkpoint(config_only, capsys):
    line = _bad(config_only.parent, capsys, [config_only], config_only.parent)
    assert "no checkpoint" in line
    assert not (config_only / "checkpoints").exists()


def test_empty_checkpoint_dir(config_only, capsys):
    (config_only / "checkpoints").mkdir()
    line = _bad(config_only.parent, capsys, [config_only], config_only.parent)
    assert "no checkpoint" in line


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--trials", "0"], "--trials: must be an integer >= 1"),
        (["--trials", "-5"], "--trials"),
        (["--seed", "-1"], "--seed: must be an integer >= 0"),
        (["--plot-worlds", "0"], "--plot-worlds: must be an integer >= 1"),
    ],
)
def test_bad_arguments(config_only, capsys, argv, words):
    line = _bad(config_only.parent, capsys, [config_only, *argv], config_only.parent)
    assert words in line


@pytest.mark.parametrize(
    "argv, words",
    [
        (["run", "--trials", "many"], "argument --trials: invalid int value: 'many'"),
        ([], "the following arguments are required: RUN_DIR"),
        (["run", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_bad_flags_one_line(capsys, argv, words):
    code = evaluate.main(argv)
    assert code == evaluate.EXIT_BAD_INPUT
    assert words in _one_error_line(capsys.readouterr().err)


def test_out_is_a_file(config_only, capsys):
    (config_only.parent / "afile").write_text("x")
    line = _bad(
        config_only.parent,
        capsys,
        [config_only, "--out", config_only.parent / "afile"],
        config_only.parent,
    )
    assert "not a directory" in line


def test_damaged_checkpoint(config_only, capsys):
    (config_only / "checkpoints" / "7").mkdir(parents=True)
    (config_only / "checkpoints" / "7" / "junk").write_text("not orbax")
    out = config_only.parent / "out"
    line = _bad(
        config_only.parent, capsys, [config_only, "--out", out], config_only.parent
    )
    assert "cannot restore checkpoint 7" in line


# --------------------------------------------------------------------- the plots


def test_episode_lengths_from_frozen_positions():
    from uavjax.plots import episode_lengths

    pos = np.zeros((6, 3, 3))
    pos[1:, 0, 0] = [1, 2, 3, 3, 3]  # moves 3 steps, then frozen
    pos[1:, 1, 2] = np.arange(1, 6)  # moves every step
    np.testing.assert_array_equal(episode_lengths(pos), [3, 5, 0])


def test_reward_curves_over_seeds_draw_the_mean_and_the_range(tmp_path, monkeypatch):
    from uavjax import plots

    figs = []
    real_save = plots.save_figure
    monkeypatch.setattr(plots, "save_figure",
                        lambda fig, out, dpi: (figs.append(fig), real_save(fig, out, dpi))[1])
    a = (np.arange(6.0), np.array([0.0, 1, 2, 3, 4, 5]))
    b = (np.arange(4.0), np.array([2.0, 3, 4, 1]))  # shorter: the mean stops at 4
    out = plots.plot_reward_curves({"TD3": [a, b], "DDPG": (np.arange(3.0), np.ones(3)),
                                    "empty": [(np.zeros(0), np.zeros(0))]},
                                   tmp_path / "m.png")
    assert out.is_file()
    ax = figs[0].axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert sorted(lines) == ["DDPG", "TD3 (mean of 2 seeds)"]
    np.testing.assert_allclose(lines["TD3 (mean of 2 seeds)"].get_ydata(), [1, 2, 3, 2])
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() == 0.0 and band.max() == 4.0  # min of seed a, max of seed b
    with pytest.raises(ValueError, match="'TD3'.*differ in shape"):
        plots.plot_reward_curves({"TD3": [a, (np.arange(2.0), np.ones(3))]},
                                 tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_plot_trajectories_mixed_outcomes(tmp_path):
    from uavjax.plots import plot_reward_curves, plot_trajectories
    from uavjax.scenes import make_scene

    urban_scene = make_scene("urban", jax.random.key(0))
    t = 40
    start = np.asarray(urban_scene.start)
    ends = start + np.array(
        [[150, 60, 10], [-80, 120, 0], [60, -200, 30], [-30, -40, 0]]
    )
    frac = np.clip(np.arange(t + 1) / np.array([30, 12, 40, 40])[:, None], 0, 1)
    pos = start + frac.T[..., None] * (ends - start)[None]  # [T+1, trials, 3]
    out = plot_trajectories(
        urban_scene,
        pos,
        np.array([0, 1, 2, 3]),
        ends,
        tmp_path / "t.png",
        title="mixed",
    )
    w, h = _png_size(out)
    assert w >= 600 and out.stat().st_size > 15_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.png"]
    curve = plot_reward_curves(
        {"a": (np.arange(5), np.arange(5.0)), "b": (np.arange(3), -np.arange(3.0))},
        tmp_path / "c.png",
    )
    assert _png_size(curve)[0] >= 600
    with pytest.raises(ValueError, match="positions"):
        plot_trajectories(
            urban_scene, pos[..., :2], np.zeros(4, int), ends, tmp_path / "bad.png"
        )
    assert not (tmp_path / "bad.png").exists()
