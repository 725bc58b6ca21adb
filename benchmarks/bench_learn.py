"""Time to a good policy: validation SR against wall-clock time and env steps (issue 28).

Each contender (a recipe: the paper's defaults, ``configs/tuned.yaml``,
``configs/fast_cpu.yaml``, ``configs/fast_gpu.yaml`` or any YAML path) is trained by
``python -m uavjax.train`` in a fresh process, once per seed, as a user would run it.
While it runs, every line the run appends to ``metrics.jsonl`` is stamped with the
seconds since the command was launched, so the times count the process start, the
scene, the compile and the validations themselves. The SR at a point is that of the
policy the run would hand over if stopped there: the best validation SR so far (over
the online and the target actor, ``train.select_target``; validation trials
``train.select_seed``). The final evaluation (``eval.json``, the evaluation trials
``train.eval_seed``) flies the policy selected at the end.

Output: JSON (every point of every run, and per contender the time and env steps to a
best validation SR of 0.8 / 0.9 / 0.95 as median and range over the seeds that reached
it, the final evaluation SR), a Markdown table on stdout and a PNG of the curves.

Usage (the lead's quiet CPU run; GPU: ``benchmarks/gpu_fast.sh``)::

    python benchmarks/bench_learn.py --recipes paper,fast_cpu --seeds 3

A tiny check that it works (numbers meaningless)::

    python benchmarks/bench_learn.py --recipes fast_cpu --seeds 1 --out /tmp/l.json \\
        --plot /tmp/l.png --set train.total_episodes=16 train.num_envs=8 \\
        train.warmup_steps=64 train.chunk_iters=10 train.select_every=1 \\
        train.eval_trials=4 env.max_steps=40
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import _common as common  # noqa: E402
from uavjax.config import CONFIG_DIR  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
#: SR levels of the time-to table.
LEVELS = (0.8, 0.9, 0.95)
#: Named recipes: None is the paper's defaults (no --config).
RECIPES: dict[str, Path | None] = {
    "paper": None,
    "tuned": CONFIG_DIR / "tuned.yaml",
    "fast_cpu": CONFIG_DIR / "fast_cpu.yaml",
    "fast_gpu": CONFIG_DIR / "fast_gpu.yaml",
}
#: Contenders another library trains: name -> (its script, the config whose task and
#: hyper-parameters it takes). ``sb3_td3``: stable-baselines3's TD3 on the gymnasium
#: adapter (CPU torch), ``benchmarks/learn_sb3.py``.
EXTERNAL: dict[str, tuple[Path, Path]] = {
    "sb3_td3": (Path(__file__).resolve().parent / "learn_sb3.py",
                CONFIG_DIR / "fast_cpu.yaml"),
}


def recipe_path(name: str) -> Path | None:
    """The config file of a recipe name (or a YAML path); SystemExit if neither."""
    if name in RECIPES:
        return RECIPES[name]
    if name in EXTERNAL:
        return EXTERNAL[name][1]
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return path.resolve()
    raise SystemExit(f"bench_learn: recipe {name!r} is neither one of "
                     f"{', '.join([*RECIPES, *EXTERNAL])} nor a YAML file")


def recipe_name(name: str) -> str:
    return name if name in RECIPES or name in EXTERNAL else Path(name).stem


def train_command(config: Path | None, seed: int, run_dir: Path, *,
                  scene: str = "urban", obs: str = "sensors",
                  overrides: Sequence[str] = (), compile_cache: bool = True,
                  script: Path | None = None) -> list[str]:
    """``python -m uavjax.train …``, or with ``script`` (an :data:`EXTERNAL` trainer)
    ``python SCRIPT`` with the same scene, obs, seed, run dir, config and overrides."""
    if script is not None:
        cmd = [sys.executable, str(script), "--scene", scene, "--obs", obs,
               "--seed", str(seed), "--run-dir", str(run_dir)]
        if config is not None:
            cmd += ["--config", str(config)]
        if not compile_cache:
            cmd.append("--no-compile-cache")
        return cmd + list(overrides)
    cmd = [sys.executable, "-m", "uavjax.train", "--scene", scene, "--obs", obs,
           "--seed", str(seed), "--run-dir", str(run_dir), "--no-progress"]
    if not compile_cache:
        cmd.append("--no-compile-cache")
    if config is not None:
        cmd += ["--config", str(config)]
    return cmd + list(overrides)


def run_one(config: Path | None, seed: int, run_dir: Path, *, scene: str = "urban",
            obs: str = "sensors", overrides: Sequence[str] = (),
            max_s: float | None = None, poll_s: float = 0.2,
            compile_cache: bool = True, script: Path | None = None) -> dict[str, Any]:
    """One training run in a fresh process; its metrics lines stamped with the time
    since launch (``t_s``). Killed after ``max_s`` (then no final evaluation).
    ``compile_cache=False`` passes ``--no-compile-cache``: every run compiles.
    ``script``: an :data:`EXTERNAL` trainer instead of ``uavjax.train``."""
    cmd = train_command(config, seed, run_dir, scene=scene, obs=obs,
                        overrides=overrides, compile_cache=compile_cache, script=script)
    metrics = run_dir / "metrics.jsonl"
    log = run_dir.parent / f"{run_dir.name}.log"
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    points: list[dict[str, Any]] = []
    done_bytes = 0
    t0 = time.perf_counter()
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)

        def read_new():
            nonlocal done_bytes
            if not metrics.is_file():
                return
            with open(metrics, "rb") as f:
                f.seek(done_bytes)
                data = f.read()
            end = data.rfind(b"\n") + 1  # only whole lines
            now = time.perf_counter() - t0
            for line in data[:end].splitlines():
                points.append({"t_s": now, **_point(json.loads(line))})
            done_bytes += end

        killed = False
        while proc.poll() is None:
            read_new()
            if max_s is not None and time.perf_counter() - t0 > max_s:
                proc.kill()
                killed = True
                break
            time.sleep(poll_s)
        proc.wait()
        total_s = time.perf_counter() - t0
        read_new()
    eval_file = run_dir / "eval.json"
    evaluation = json.loads(eval_file.read_text()) if eval_file.is_file() else None
    if proc.returncode != 0 and not killed:
        tail = log.read_text().strip().splitlines()[-5:]
        raise SystemExit(f"bench_learn: {' '.join(cmd)} failed ({proc.returncode}): "
                         + " | ".join(tail))
    return {"seed": seed, "command": " ".join(cmd), "total_s": total_s,
            "killed_at_max_s": killed, "points": points,
            "eval": None if evaluation is None else _eval_summary(evaluation)}


def _point(line: Mapping[str, Any]) -> dict[str, Any]:
    keep = ("chunk", "episodes", "env_steps", "wall_s", "updates_per_s", "val/sr",
            "val/target_sr", "ma_reward")
    return {k: line[k] for k in keep if k in line}


def _eval_summary(ev: Mapping[str, Any]) -> dict[str, Any]:
    keep = ("sr", "collision_rate", "timeout_rate", "trials", "weighted_ass",
            "selected", "wall_s")
    return {k: ev[k] for k in keep if k in ev}


def best_so_far(points: Sequence[Mapping[str, Any]]) -> list[dict[str, float]]:
    """``[{t_s, env_steps, sr}]`` at every validation: the best validation SR yet."""
    out, best = [], -1.0
    for p in points:
        if "val/sr" not in p:
            continue
        best = max(best, p["val/sr"], p.get("val/target_sr", -1.0))
        out.append({"t_s": p["t_s"], "env_steps": p["env_steps"], "sr": best})
    return out


def time_to(curve: Sequence[Mapping[str, float]], level: float) -> dict[str, Any] | None:
    """The first point of a best-so-far curve at or above ``level`` (None: never)."""
    for p in curve:
        if p["sr"] >= level - 1e-9:
            return {"t_s": p["t_s"], "env_steps": p["env_steps"]}
    return None


def _spread(values: Sequence[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def summarise(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per-contender summary over its seeds: time and env steps to each level (median
    and range over the seeds that reached it, and how many did), final SR."""
    curves = [best_so_far(r["points"]) for r in runs]
    out: dict[str, Any] = {"seeds": len(runs), "to": {}}
    for level in LEVELS:
        hits = [h for h in (time_to(c, level) for c in curves) if h is not None]
        out["to"][f"{level:g}"] = {
            "reached": len(hits),
            "t_s": _spread([h["t_s"] for h in hits]),
            "env_steps": _spread([h["env_steps"] for h in hits]),
        }
    evals = [r["eval"]["sr"] for r in runs if r["eval"] is not None]
    out["eval_sr"] = _spread(evals)
    out["eval_runs"] = len(evals)
    out["total_s"] = _spread([r["total_s"] for r in runs])
    return out


def _fmt_spread(s: Mapping[str, float] | None, reached: int, seeds: int,
                fmt: str) -> str:
    """``median [min, max] (reached/seeds)``; ``fmt`` a format spec, or ``"k"`` for
    counts as ``224k``."""
    if s is None:
        return f"— (0/{seeds})"

    def one(x):
        return common.fmt_rate(x) if fmt == "k" else format(x, fmt)

    text = one(s["median"])
    if s["min"] != s["max"]:
        text += f" [{one(s['min'])}, {one(s['max'])}]"
    return text + ("" if reached == seeds else f" ({reached}/{seeds})")


def table(data: Mapping[str, Any]) -> str:
    """Markdown: per contender the time (s) and env steps to each SR level, median
    [min, max] over seeds (n/seeds when not all reached it), and the final SR."""
    head = ["contender", "seeds"]
    for level in LEVELS:
        head += [f"time to {level:g} (s)", f"env steps to {level:g}"]
    head += ["final eval SR", "run (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, c in data["contenders"].items():
        s = c["summary"]
        row = [name, str(s["seeds"])]
        for level in LEVELS:
            t = s["to"][f"{level:g}"]
            row += [_fmt_spread(t["t_s"], t["reached"], s["seeds"], ".0f"),
                    _fmt_spread(t["env_steps"], t["reached"], s["seeds"], "k")]
        row += [_fmt_spread(s["eval_sr"], s["eval_runs"], s["seeds"], ".2f"),
                _fmt_spread(s["total_s"], s["seeds"], s["seeds"], ".0f")]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def plot(data: Mapping[str, Any], path: Path) -> Path:
    """Best validation SR against time since launch and against env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for i, (name, c) in enumerate(data["contenders"].items()):
        colour = f"C{i}"
        for j, run in enumerate(c["runs"]):
            curve = best_so_far(run["points"])
            if not curve:
                continue
            label = name if j == 0 else None
            for ax, x in zip(axes, ("t_s", "env_steps"), strict=True):
                ax.step([p[x] for p in curve], [p["sr"] for p in curve], where="post",
                        color=colour, alpha=0.8, label=label)
    for level in LEVELS:
        for ax in axes:
            ax.axhline(level, color="grey", lw=0.5, ls=":")
    for ax in axes:
        ax.set_xlim(left=0)
        ax.set_ylim(0, 1.02)
    axes[0].set_xlabel("seconds since the command started (compile included)")
    axes[1].set_xlabel("env steps")
    axes[0].set_ylabel("best validation SR so far")
    axes[0].legend(loc="lower right")
    fig.suptitle(f"{data['scene']}, {data['obs']}: time to a good policy "
                 f"({data['device']})")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_contenders(recipes: Sequence[str], seeds: Sequence[int], runs_dir: Path, *,
                   scene: str, obs: str, overrides: Sequence[str],
                   max_s: float | None, compile_cache: bool = True) -> dict[str, Any]:
    contenders: dict[str, Any] = {}
    for recipe in recipes:
        config = recipe_path(recipe)
        name = recipe_name(recipe)
        script = EXTERNAL[recipe][0] if recipe in EXTERNAL else None
        runs = []
        for seed in seeds:
            run_dir = runs_dir / f"{name}-s{seed}"
            print(f"# {name} seed {seed}: {run_dir}", flush=True)
            run = run_one(config, seed, run_dir, scene=scene, obs=obs,
                          overrides=overrides, max_s=max_s,
                          compile_cache=compile_cache, script=script)
            curve = best_so_far(run["points"])
            last = f"best val SR {curve[-1]['sr']:.2f}" if curve else "no validation"
            sr = run["eval"]["sr"] if run["eval"] else None
            print(f"#   {run['total_s']:.0f} s, {last}, final eval SR {sr}", flush=True)
            runs.append(run)
        contenders[name] = {
            "config": None if config is None else str(config.relative_to(ROOT)
                                                      if config.is_relative_to(ROOT)
                                                      else config),
            "trainer": "uavjax.train" if script is None else str(
                script.relative_to(ROOT)),
            "runs": runs, "summary": summarise(runs)}
    return contenders


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--recipes", type=common.str_list, default=["paper", "fast_cpu"],
                   help=f"comma-separated: {', '.join([*RECIPES, *EXTERNAL])} or YAML "
                   "paths")
    p.add_argument("--seeds", type=int, default=3, help="seeds per contender")
    p.add_argument("--seed0", type=int, default=0, help="first seed")
    p.add_argument("--scene", default="urban")
    p.add_argument("--obs", default="sensors", choices=("sensors", "depth"))
    p.add_argument("--max-s", type=float, default=None,
                   help="kill a run after this many seconds (no final evaluation)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="overrides applied to every contender (e.g. for a tiny check)")
    p.add_argument("--no-compile-cache", action="store_true",
                   help="every run compiles afresh (default: the persistent cache, as "
                   "a user's second run finds it; the first run fills it)")
    p.add_argument("--runs-dir", type=Path, default=None,
                   help="where the runs go (default: a temporary folder)")
    p.add_argument("--out", type=Path, default=None,
                   help="JSON (default benchmarks/results/learn_<device>.json)")
    p.add_argument("--plot", type=Path, default=None,
                   help="PNG (default: the JSON's path with .png)")
    args = p.parse_args(argv)
    if args.seeds < 1:
        raise SystemExit("bench_learn: --seeds must be >= 1")
    for r in args.recipes:
        recipe_path(r)
    env = common.print_environment("time to a good policy (bench_learn)")
    out = args.out or common.default_json_path("learn")
    runs_dir = args.runs_dir or Path(tempfile.mkdtemp(prefix="uavjax-learn-"))
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    contenders = run_contenders(args.recipes, seeds, runs_dir, scene=args.scene,
                                obs=args.obs, overrides=args.set, max_s=args.max_s,
                                compile_cache=not args.no_compile_cache)
    data = {"benchmark": "learn", "scene": args.scene, "obs": args.obs,
            "device": env["device"], "levels": list(LEVELS), "seeds": seeds,
            "overrides": args.set, "max_s": args.max_s,
            "compile_cache": not args.no_compile_cache,
            "sr_definition": "best validation SR so far (online or target actor, "
            "train.eval_trials trials, train.select_seed); time since the train "
            "command was launched", "contenders": contenders,
            "environment": env, "command": common.command_line(__file__, argv)}
    common.write_json(out, data)
    png = plot(data, args.plot or out.with_suffix(".png"))
    print(table(data))
    print(f"# wrote {out} and {png}; runs in {runs_dir}")
    return 0


if __name__ == "__main__":
    sys.stdout.reconfigure(line_buffering=True)  # progress lines as they come
    raise SystemExit(main())
