"""The human-in-the-loop table: SR and weighted ASS of the baselines and the -H models.

``python benchmarks/hitl_table.py RUNS`` reads every ``RUNS/*/eval.json`` (written by
``python -m uavjax.train`` after training: 100 fixed-seed trials) and every
``RUNS/*/classifier/classifier.json``, and prints Markdown: one row per run, then per
model the mean ± sd over seeds, in the form of the paper's tables (SR ↑, weighted ASS ↓),
and the classifiers' held-out scores. Used by ``benchmarks/hitl_suite.sh``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import yaml


def model_name(ev: dict) -> str:
    h = "-H" if ev.get("avoidance", "none") != "none" else ""
    obs = "distance sensor" if ev.get("obs") == "sensors" else ev.get("obs", "?")
    return f"{ev['algo'].upper()}{h} ({obs})"


def fmt(values: list[float | None], digits: int) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "–"
    if len(vals) == 1:
        return f"{vals[0]:.{digits}f}"
    return f"{np.mean(vals):.{digits}f} ± {np.std(vals):.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python benchmarks/hitl_table.py RUNS_DIR", file=sys.stderr)
        return 2
    root = Path(argv[0])
    rows = []
    for ev_path in sorted(root.glob("*/eval.json")):
        ev = json.loads(ev_path.read_text())
        cfg = yaml.safe_load((ev_path.parent / "config.yaml").read_text())
        rows.append({"run": ev_path.parent.name, "model": model_name(ev),
                     "seed": cfg["train"]["seed"], **ev})
    print(f"Runs in {root}: {len(rows)}\n")
    print("| run | model | seed | SR | weighted ASS | collision | episodes | env steps "
          "| train wall (s) |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        ass = "–" if r["weighted_ass"] is None else f"{r['weighted_ass']:.1f}"
        print(f"| {r['run']} | {r['model']} | {r['seed']} | {r['sr']:.2f} | {ass} | "
              f"{r['collision_rate']:.2f} | {r['episodes']} | {r['env_steps']} | "
              f"{r['train_wall_s']:.0f} |")
    print("\n| Model | seeds | SR ↑ | Weighted-ASS ↓ | collision |")
    print("|---|---:|---:|---:|---:|")
    for model in sorted({r["model"] for r in rows}):
        rs = [r for r in rows if r["model"] == model]
        print(f"| {model} | {len(rs)} | {fmt([r['sr'] for r in rs], 2)} | "
              f"{fmt([r['weighted_ass'] for r in rs], 1)} | "
              f"{fmt([r['collision_rate'] for r in rs], 2)} |")
    clfs = sorted(root.glob("*/classifier/classifier.json"))
    if clfs:
        print("\n| classifier | labels | avoidance (train) | held-out F1 | precision | "
              "recall | accuracy |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for path in clfs:
            info = json.loads(path.read_text())
            h = info.get("heldout") or {}
            print(f"| {path.parent.parent.name} ({info.get('labels_source')}) | "
                  f"{info.get('labelled')} | {info['train']['positives']} | "
                  f"{h.get('f1', float('nan')):.3f} | {h.get('precision', float('nan')):.3f}"
                  f" | {h.get('recall', float('nan')):.3f} | "
                  f"{h.get('accuracy', float('nan')):.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
