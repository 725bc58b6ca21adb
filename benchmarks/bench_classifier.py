"""How well the avoidance classifier learns the expert rule from a dataset's features.

``python benchmarks/bench_classifier.py DATASET`` labels every group of a dataset (from
``python -m uavjax.collect``) by several settings of the expert rule (look-ahead m :
climb m : any|last), trains the classifier of ``uavjax.classifier`` with its defaults on
each, over ``--splits`` held-out splits (whole episodes, 20 %), and prints the held-out
F1, precision, recall and accuracy (mean ± sd over the splits) and the share of
avoidance groups. ``--sizes`` repeats it on the first N groups of each split's training
rows (a learning curve). JSON to ``benchmarks/results/classifier_<device>.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402


def parse_rules(text: str) -> list[tuple[float, float, str]]:
    out = []
    for item in text.split(","):
        la, climb, rule = item.split(":")
        out.append((float(la), float(climb), rule))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("dataset", type=Path)
    p.add_argument("--rules", default="40:5:last,40:5:any,30:5:any,25:5:last,25:5:any,"
                   "25:2:any", help="look-ahead:climb:any|last, comma separated")
    p.add_argument("--splits", type=int, default=3, help="held-out splits (seeds)")
    p.add_argument("--sizes", default="", help="training-set sizes (default: all)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)

    import jax.numpy as jnp

    from uavjax import classifier as clf
    from uavjax.collect import load_dataset
    from uavjax.label import ExpertRule, expert_verdicts

    env = _common.print_environment("avoidance classifier against the expert rule")
    ds = load_dataset(args.dataset)
    x, ep = ds.arrays["features"], ds.arrays["episode"]
    sizes = _common.int_list(args.sizes) if args.sizes else [0]
    cfg = clf.ClassifierConfig(holdout=0.0)
    predict = clf.make_predict(cfg)
    rows = []
    print(f"dataset {ds.path} (id {ds.id}): {ds.num_groups} groups, "
          f"{len(np.unique(ep))} episodes, features {list(x.shape[1:])}; classifier "
          f"{cfg.hidden}, l2 {cfg.l2}, {cfg.steps} steps\n")
    print("| look-ahead (m) | climb (m) | rule | train groups | avoidance share | "
          "held-out F1 | precision | recall | accuracy |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|")
    for la, climb, rule in parse_rules(args.rules):
        v = expert_verdicts(ds, ExpertRule(rule, la, climb))
        y = (v.any(axis=1) if rule == "any" else v[:, -1]).astype(np.int8)
        for size in sizes:
            runs = []
            t0 = time.perf_counter()
            for split in range(args.splits):
                held = clf.heldout_episodes(ep, 0.2, split)
                train = np.flatnonzero(~held)
                if size:
                    train = np.random.default_rng(split).permutation(train)[:size]
                params, _ = clf.train_classifier(x[train], y[train], ep[train], cfg)
                prob = np.asarray(predict(params, jnp.asarray(x[held])))
                runs.append({**clf.scores(y[held], prob), "train": len(train)})
            stat = {k: (float(np.mean([r[k] for r in runs])),
                        float(np.std([r[k] for r in runs])))
                    for k in ("f1", "precision", "recall", "accuracy")}
            row = {"lookahead": la, "climb": climb, "rule": rule,
                   "avoidance_share": float(y.mean()),
                   "train_groups": int(np.mean([r["train"] for r in runs])),
                   "splits": runs, **{k: v[0] for k, v in stat.items()},
                   **{f"{k}_sd": v[1] for k, v in stat.items()},
                   "seconds": time.perf_counter() - t0}
            rows.append(row)
            print(f"| {la:g} | {climb:g} | {rule} | {row['train_groups']} | "
                  f"{row['avoidance_share']:.3f} | {stat['f1'][0]:.3f} ± "
                  f"{stat['f1'][1]:.3f} | {stat['precision'][0]:.3f} | "
                  f"{stat['recall'][0]:.3f} | {stat['accuracy'][0]:.3f} |", flush=True)
    path = args.json or _common.default_json_path("classifier")
    _common.write_json(path, {"environment": env, "dataset": str(ds.path),
                              "dataset_id": ds.id, "groups": ds.num_groups,
                              "config": {"hidden": list(cfg.hidden), "l2": cfg.l2,
                                         "steps": cfg.steps}, "rows": rows})
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
