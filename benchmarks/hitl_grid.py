"""Issue 24's grid: does the avoidance state help? Arms × seeds per scene and algorithm.

The arms are ``benchmarks/grids/hitl_designs.yaml`` (a template: the plain model, the
plain model with the bearing reading, the expert flag, the classifier flag with and
without the bearing reading, and the alternative avoidance designs). One call runs the
paper's timeline (fig. 5) around :mod:`learn_grid`, every stage resumable:

1. ``base``: the arms that need no classifier (learn_grid, ``--jobs`` side by side);
2. ``classifiers``: from the plain arm's seed-0 run, ``--groups`` groups collected
   twice (with the bearing reading in the classifier's inputs, and without:
   ``env.avoidance.bearing_reading``), labelled by the expert rule (``python -m
   uavjax.label --expert --rule any``), a classifier trained on each;
3. ``hitl``: every arm (the finished runs are skipped);
4. the summary JSON (provenance from ``benchmarks/_common.py``): learn_grid's summary
   (per run SR with its 95 % Wilson interval and weighted ASS; per arm the mean with its
   95 % t interval and the sample sd; SR paired by seed against the plain arm and in
   the template's comparisons), weighted ASS paired by seed for the same pairs, the
   classifiers' held-out scores, and convergence: per run the episodes until the
   ma-reward first reaches each of ``--levels`` and until the validation SR first
   reaches ``--val-sr`` (``episodes.csv``, ``metrics.jsonl``), across seeds and paired.

"better" / "worse" only when the 95 % interval of the paired difference excludes 0
(:func:`uavjax.stats.compare`), else "no significant difference"; a claim only with
>= 5 seeds. The ma-reward includes r_sec in the -H arms and the arms' rewards differ,
so its levels compare arms of one reward design only; the validation SR compares all.

    python benchmarks/hitl_grid.py --scene urban --algo td3 --jobs 12     # GPU
    python benchmarks/hitl_grid.py --scene urban --algo td3 --jobs 1 \\
        --arms plain,plain_bearing,expert,clf,clf_alt                     # 2-core CPU
    python benchmarks/hitl_grid.py ... --summary-only                     # summarise

Writes ``benchmarks/results/grid_hitl_<scene>_<algo>_<device>.json`` (``--summary``);
runs live in ``runs/hitl_grid/<scene>_<algo>`` (``--runs``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import learn_grid  # noqa: E402
from _common import RESULTS_DIR, device_slug, write_json  # noqa: E402

from uavjax import stats  # noqa: E402
from uavjax.config import ConfigError  # noqa: E402
from uavjax.tables import MISSING, ci, num, table  # noqa: E402

TEMPLATE = Path(__file__).resolve().parent / "grids" / "hitl_designs.yaml"
#: The classifiers: name -> env.avoidance.bearing_reading of the groups they learn from.
CLASSIFIERS = {"classifier": True, "classifier_nobearing": False}
#: The arm whose seed-0 policy flies the groups.
SOURCE_ARM, SOURCE_SEED = "plain", 0
#: The paper's statements on convergence (section 4, fig. 7), for the docs' table.
PAPER = {
    "urban": "DDPG-H reaches ma-reward 45 at about episode 200 (converges there by "
             "600); DDPG-H (depth) and TD3-H (depth) reach 25 sooner than DDPG / TD3 "
             "(depth), at about episode 200 and 300.",
    "rural": "DDPG-H and DDPG (depth) reach 20 at about episode 300; TD3-H (depth) "
             "converges at about 20 by episode 800, TD3 (depth) at 10 by 1200.",
    "forest": "DDPG-H reaches 5 sooner than DDPG, at about episode 800.",
}


# --------------------------------------------------------------------------- the grid


def fill(template: str, values: Mapping[str, str]) -> str:
    """The template's text with ``{name}`` replaced by ``values[name]`` (each once)."""
    out = template
    for k, v in values.items():
        out = out.replace("{" + k + "}", v)
    left = [w for w in ("scene", "algo", "config", *CLASSIFIERS) if "{" + w + "}" in out]
    if left:
        raise ConfigError(f"{TEMPLATE}: {{{left[0]}}} left unfilled")
    return out


def needs_classifier(arm: Mapping[str, Any]) -> bool:
    """Whether an arm's flags name a classifier (a placeholder of the template)."""
    return any("{" + c + "}" in str(f) for f in arm.get("train", []) for c in CLASSIFIERS)


def write_grids(runs: Path, values: Mapping[str, str]) -> tuple[Path, Path]:
    """The filled grid (``runs/arms.yaml``) and the one of the arms that need no
    classifier (``runs/arms_base.yaml``)."""
    raw = yaml.safe_load(TEMPLATE.read_text())
    base = dict(raw, arms=[a for a in raw["arms"] if not needs_classifier(a)])
    names = {a["name"] for a in base["arms"]}
    base["comparisons"] = [p for p in raw.get("comparisons", [])
                           if p[0] in names and p[1] in names]
    runs.mkdir(parents=True, exist_ok=True)
    full_path, base_path = runs / "arms.yaml", runs / "arms_base.yaml"
    full_path.write_text(fill(TEMPLATE.read_text(), values))
    base_path.write_text(fill(yaml.safe_dump(base, allow_unicode=True, sort_keys=False),
                              values))
    return full_path, base_path


def restrict(grid: learn_grid.Grid, names: Sequence[str] | None,
             seeds: Sequence[int] | None = None) -> learn_grid.Grid:
    """The grid of the arms ``names`` (and the plain arm) and the ``seeds`` only, with
    the comparisons among those arms; None keeps all."""
    if seeds is not None:
        grid = grid._replace(seeds=tuple(s for s in grid.seeds if s in seeds))
    if names is None:
        return grid
    keep = {*names, SOURCE_ARM}
    return grid._replace(arms=tuple(a for a in grid.arms if a.name in keep),
                         comparisons=tuple(p for p in grid.comparisons
                                           if p[0] in keep and p[1] in keep))


# --------------------------------------------------------------------------- classifiers


def _collect(run_dir: str, out: str, groups: int, num_envs: int, bearing: bool) -> None:
    """In a child process (its JAX memory goes with it): the groups of ``run_dir``'s
    policy, the classifier's inputs with or without the bearing reading."""
    from uavjax.collect import CollectConfig
    from uavjax.pipeline.collect_run import collect_run
    collect_run(run_dir, out, CollectConfig(groups=groups, num_envs=num_envs,
                                            depth=False),
                changes={"env": {"avoidance": {"bearing_reading": bearing}}},
                overwrite=True)


def train_classifiers(runs: Path, groups: int, num_envs: int,
                      python: str = sys.executable) -> dict[str, Path]:
    """Each classifier of :data:`CLASSIFIERS` (kept if trained before); ``{name: dir}``.

    Raises:
      ConfigError: the source run is not finished, or a stage failed (its log named).
    """
    source = runs / SOURCE_ARM / f"s{SOURCE_SEED}"
    if not learn_grid.train_done(source):
        raise ConfigError(f"classifiers: {source} has not finished (run the base arms "
                          "first)")
    out = {}
    for name, bearing in CLASSIFIERS.items():
        clf = runs / "classifiers" / name
        out[name] = clf
        if (clf / "classifier.json").is_file():
            continue
        ds = runs / "datasets" / name
        log = runs / "classifiers" / f"{name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        child = multiprocessing.get_context("spawn").Process(
            target=_collect, args=(str(source), str(ds), groups, num_envs, bearing))
        child.start()
        child.join()
        if child.exitcode != 0:
            raise ConfigError(f"classifiers: collecting {ds} failed (exit "
                              f"{child.exitcode})")
        with log.open("w") as fh:
            for cmd in ([python, "-m", "uavjax.label", str(ds), "--expert", "--rule",
                         "any", "--overwrite"],
                        [python, "-m", "uavjax.classifier", "train", str(ds),
                         str(ds / "labels_expert.jsonl"), "--out", str(clf),
                         "--overwrite"]):
                fh.write("$ " + " ".join(cmd) + "\n")
                fh.flush()
                if subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT) != 0:
                    raise ConfigError(f"classifiers: {cmd[2]} failed (see {log})")
        print(f"classifier {name}: {clf}", flush=True)
    return out


def classifier_scores(runs: Path) -> dict[str, Any]:
    """The held-out scores of each trained classifier (its ``classifier.json``)."""
    out = {}
    for name in CLASSIFIERS:
        path = runs / "classifiers" / name / "classifier.json"
        if path.is_file():
            info = json.loads(path.read_text())
            out[name] = {k: info[k] for k in ("heldout", "labelled", "feature_names",
                                              "dataset") if k in info}
    return out


# --------------------------------------------------------------------------- convergence


def first_episode(points: Sequence[tuple[float, float]], level: float) -> float | None:
    """The first ``episode`` of ``(episode, value)`` points whose value reaches
    ``level``; None if none does."""
    for ep, v in points:
        if v is not None and not math.isnan(v) and v >= level:
            return ep
    return None


def ma_reward_points(run_dir: Path) -> list[tuple[float, float]]:
    """``(episode, ma_reward)`` per finished episode (``episodes.csv``)."""
    path = run_dir / "episodes.csv"
    if not path.is_file():
        return []
    with path.open() as fh:
        return [(float(r["episode"]), float(r["ma_reward"])) for r in csv.DictReader(fh)
                if r.get("ma_reward") not in (None, "")]


def validation_points(run_dir: Path) -> list[tuple[float, float]]:
    """``(episodes, validation SR)`` per validation (``metrics.jsonl``)."""
    path = run_dir / "metrics.jsonl"
    out = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                m = json.loads(line)
            except json.JSONDecodeError:
                continue
            if "val/sr" in m and "episodes" in m:
                out.append((float(m["episodes"]), float(m["val/sr"])))
    return out


def run_convergence(run_dir: Path, levels: Sequence[float], val_sr: float
                    ) -> dict[str, Any]:
    """Per run: episodes until the ma-reward reaches each level (``ma_<level>``) and
    until the validation SR reaches ``val_sr`` (``val_sr``); None where never."""
    ma, val = ma_reward_points(run_dir), validation_points(run_dir)
    out: dict[str, Any] = {f"ma_{lv:g}": first_episode(ma, lv) for lv in levels}
    out["val_sr"] = first_episode(val, val_sr)
    out["episodes"] = ma[-1][0] if ma else None
    return out


def convergence(grid: learn_grid.Grid, runs: Path, levels: Sequence[float],
                val_sr: float) -> dict[str, dict[str, dict[str, Any]]]:
    """``{arm: {seed: run_convergence}}`` of every finished run."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for arm in grid.arms:
        out[arm.name] = {}
        for seed in grid.seeds:
            run_dir = runs / arm.name / f"s{seed}"
            if learn_grid.train_done(run_dir):
                out[arm.name][str(seed)] = run_convergence(run_dir, levels, val_sr)
    return out


def across_seeds(per_seed: Mapping[str, Mapping[str, Any]], key: str) -> dict[str, Any]:
    """Seeds that reached it, and the mean episodes with its 95 % t interval over them."""
    got = [v[key] for v in per_seed.values() if v.get(key) is not None]
    out: dict[str, Any] = {"reached": len(got), "runs": len(per_seed)}
    if got:
        s = stats.mean_interval(got)
        out.update(mean=s.mean, t95_low=s.interval.low, t95_high=s.interval.high,
                   sample_sd=s.sd)
    return out


def hitl_summary(grid: learn_grid.Grid, runs: Path, levels: Sequence[float],
                 val_sr: float, settings: Mapping[str, Any],
                 statuses: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """learn_grid's summary, and weighted ASS, convergence and the classifiers."""
    data = learn_grid.summary(grid, runs, statuses)
    results = learn_grid.collect_results(grid, runs)
    conv = convergence(grid, runs, levels, val_sr)
    keys = [*(f"ma_{lv:g}" for lv in levels), "val_sr"]
    pairs = grid.pairs()
    for c in data["comparisons"]:
        c["weighted_ass"] = learn_grid.compare_paired(
            results.get(c["row"], {}), results.get(c["reference"], {}), "weighted_ass",
            higher_is_better=False)
    data["convergence"] = {
        "levels": list(levels), "val_sr": val_sr,
        "runs": conv,
        "rows": {arm: {k: across_seeds(per, k) for k in keys} for arm, per in conv.items()},
        # fewer episodes is better; paired over the seeds where both runs reached it
        "comparisons": [{"row": a, "reference": b, **{
            k: learn_grid.compare_paired(conv.get(a, {}), conv.get(b, {}), k,
                                         higher_is_better=False) for k in keys}}
            for a, b in pairs],
        "note": "episodes: finished episodes across envs; ma-reward as the paper's "
                "(r_sec included in -H arms, so its levels compare one reward design "
                "only); None where never reached",
    }
    data["classifiers"] = classifier_scores(runs)
    data["settings"] = dict(settings)
    data["paper_convergence"] = PAPER.get(settings.get("scene", ""), "")
    return data


# --------------------------------------------------------------------------- markdown


def _diff_cell(vs: Mapping[str, Any] | None, digits: int = 2) -> str:
    if not vs:
        return MISSING
    return (f"{vs['difference']:+.{digits}f} {ci(vs['low'], vs['high'], digits)} "
            f"({vs['verdict']}, n = {len(vs['seeds'])})")


def _episodes_cell(s: Mapping[str, Any]) -> str:
    if not s.get("reached"):
        return f"never (0/{s['runs']})"
    mean = f"{s['mean']:.0f}"
    if s["reached"] > 1 and not math.isnan(s["t95_low"]):
        mean += f" {ci(s['t95_low'], s['t95_high'], 0)}"
    return f"{mean} ({s['reached']}/{s['runs']})"


def markdown(data: Mapping[str, Any]) -> str:
    """learn_grid's table; the paired differences on SR and weighted ASS; convergence."""
    parts = [learn_grid.markdown(data)]
    label = {k: v["label"] for k, v in data["rows"].items()}
    body = [[label.get(c["row"], c["row"]), label.get(c["reference"], c["reference"]),
             _diff_cell(c["sr"]), _diff_cell(c.get("weighted_ass"), 1)]
            for c in data.get("comparisons", [])]
    if body:
        parts.append("Paired by seed, row − reference, 95 % t interval of the "
                     "differences:\n\n" + table(
                         ["Row", "Reference", "ΔSR ↑", "Δ weighted ASS ↓"], body,
                         "llll"))
    conv = data.get("convergence")
    if conv and any(v for v in conv["runs"].values()):
        keys = [*(f"ma_{lv:g}" for lv in conv["levels"]), "val_sr"]
        header = ["Arm", *(f"ma-reward ≥ {lv:g}" for lv in conv["levels"]),
                  f"validation SR ≥ {conv['val_sr']:g}"]
        rows = [[label.get(arm, arm), *(_episodes_cell(r[k]) for k in keys)]
                for arm, r in conv["rows"].items() if conv["runs"].get(arm)]
        parts.append("Episodes until (mean [95 % t] over the seeds that got there; "
                     "seeds that did):\n\n" + table(header, rows, "l" + "r" * len(keys)))
    if data.get("paper_convergence"):
        parts.append(f"The paper (fig. 7): {data['paper_convergence']}")
    clf = data.get("classifiers") or {}
    lines = []
    for name, info in clf.items():
        held = info.get("heldout") or {}
        scores = ", ".join(f"{k} {num(held[k])}" for k in ("accuracy", "precision",
                                                           "recall", "f1")
                           if isinstance(held.get(k), (int, float)))
        lines.append(f"{name}: {scores or 'no held-out scores recorded'}")
    if lines:
        parts.append("Classifiers (held out): " + "; ".join(lines) + ".")
    return "\n\n".join(parts)


# --------------------------------------------------------------------------- command


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scene", default="urban", help="scene preset (urban)")
    p.add_argument("--algo", default="td3", choices=("td3", "ddpg"))
    p.add_argument("--config", default="configs/fast_cpu.yaml",
                   help="training config every arm shares (configs/fast_cpu.yaml)")
    p.add_argument("--runs", type=Path, help="default runs/hitl_grid/<scene>_<algo>")
    p.add_argument("--summary", type=Path, help="default benchmarks/results/"
                   "grid_hitl_<scene>_<algo>_<device>.json")
    p.add_argument("--jobs", type=int, default=1, help="runs side by side (1)")
    p.add_argument("--arms", help="only these arms (comma separated; the classifiers "
                   "are trained only if one of them needs one)")
    p.add_argument("--seeds", help="only these seeds (comma separated)")
    p.add_argument("--time-limit", type=float, metavar="S",
                   help="stop the runs after S seconds in all (the stages share them); "
                   "a rerun resumes")
    p.add_argument("--groups", type=int, default=2000, help="groups per classifier")
    p.add_argument("--collect-envs", type=int, default=64, help="UAVs flown together "
                   "while collecting (64)")
    p.add_argument("--levels", default="10,25,45",
                   help="ma-reward levels (the paper's 25 and 45; default 10,25,45)")
    p.add_argument("--val-sr", type=float, default=0.8, help="validation SR level (0.8)")
    p.add_argument("--extra-train", default="", metavar="FLAGS",
                   help="flags added to every training (a tiny smoke check)")
    p.add_argument("--summary-only", action="store_true",
                   help="run nothing: summarise the finished runs")
    p.add_argument("--dry-run", action="store_true",
                   help="write the filled grids and print the base arms' commands")
    return p


def _levels(text: str) -> list[float]:
    try:
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--levels: numbers separated by commas, got {text!r}") from None
    if not out:
        raise ConfigError("--levels: at least one level")
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        levels = _levels(args.levels)
        if not 0.0 < args.val_sr <= 1.0:
            raise ConfigError(f"--val-sr: in (0, 1], got {args.val_sr}")
        if args.groups < 1 or args.collect_envs < 1:
            raise ConfigError("--groups / --collect-envs: must be >= 1")
        if not Path(args.config).is_file():
            raise ConfigError(f"--config: {args.config} is no file")
        runs = args.runs or Path("runs") / "hitl_grid" / f"{args.scene}_{args.algo}"
        clf = {n: str((runs / "classifiers" / n).resolve()) for n in CLASSIFIERS}
        values = {"scene": args.scene, "algo": args.algo, "config": args.config, **clf}
        full_path, base_path = write_grids(runs, values)
        grid = learn_grid.load_grid(full_path)
        chosen = (None if args.arms is None
                  else [a.strip() for a in args.arms.split(",") if a.strip()])
        _, seeds = learn_grid._select(grid, args.arms, args.seeds)  # checked
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    summary_path = args.summary or RESULTS_DIR / f"grid_{grid.name}_{device_slug()}.json"
    start = time.monotonic()
    common = ["--runs", str(runs), "--jobs", str(args.jobs),
              "--summary", str(runs / "learn_grid_summary.json")]

    def limit() -> list[str]:  # the time left of --time-limit, for the next stage
        if args.time_limit is None:
            return []
        return ["--time-limit", f"{max(1.0, args.time_limit - (time.monotonic() - start)):.0f}"]

    if args.seeds:
        common += ["--seeds", args.seeds]
    if args.extra_train:
        common += ["--extra-train", args.extra_train]
    base_names = {a.name for a in learn_grid.load_grid(base_path).arms}
    rc = 0
    if not args.summary_only:
        base_arms = [a for a in (chosen or base_names) if a in base_names]
        if SOURCE_ARM not in base_arms:
            base_arms.insert(0, SOURCE_ARM)  # the classifiers' groups come from it
        argv1 = [str(base_path), *common, "--arms", ",".join(base_arms)]
        if args.dry_run:
            return learn_grid.main([*argv1, "--dry-run"])
        rc = learn_grid.main([*argv1, *limit()])
        hitl_arms = [a.name for a in grid.arms if a.name not in base_names
                     and (chosen is None or a.name in chosen)]
        if hitl_arms and learn_grid.train_done(runs / SOURCE_ARM / f"s{SOURCE_SEED}"):
            try:
                train_classifiers(runs, args.groups, args.collect_envs)
            except ConfigError as e:
                print(f"error: {e}", file=sys.stderr)
                return 1
            rc = max(rc, learn_grid.main([str(full_path), *common, *limit(),
                                          "--arms", ",".join(hitl_arms)]))
        elif hitl_arms:
            print(f"the -H arms wait for {runs / SOURCE_ARM / f's{SOURCE_SEED}'} (the "
                  "classifiers' groups come from it): run again", flush=True)
    settings = {k: getattr(args, k) for k in ("scene", "algo", "config", "groups",
                                              "extra_train")}
    data = hitl_summary(restrict(grid, chosen, seeds), runs, levels, args.val_sr,
                        settings)
    write_json(summary_path, data)
    print(markdown(data))
    print(f"wrote {summary_path}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
