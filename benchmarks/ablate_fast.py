"""What each line of a fast recipe buys: the recipe, then the recipe with one lever put
back to the paper's value (or moved), each trained a few seeds (issue 28).

Every variant runs as ``benchmarks/bench_learn.py`` runs a contender (a fresh ``python -m
uavjax.train`` per seed, its metrics stamped with the time since launch); the table
gives per variant the time and env steps to a best validation SR of 0.9 and 0.95
(median [range] over seeds), the final evaluation SR and the update rate. On a shared
machine compare the env-step columns (and the SR), not the times.

Usage (the lead's quiet CPU run)::

    python benchmarks/ablate_fast.py --base fast_cpu --seeds 3

A tiny check that it works (numbers meaningless)::

    python benchmarks/ablate_fast.py --seeds 1 --variants recipe,n_step_1 \\
        --out /tmp/a.json --set train.total_episodes=16 train.num_envs=8 \\
        train.warmup_steps=64 train.chunk_iters=10 train.select_every=1 \\
        train.eval_trials=4 env.max_steps=40
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import _common as common  # noqa: E402
from benchmarks import bench_learn  # noqa: E402

#: name -> (what it changes, overrides on top of the base recipe). "recipe" is the base.
VARIANTS: dict[str, tuple[str, list[str]]] = {
    "recipe": ("the recipe as shipped", []),
    "n_step_1": ("one-step TD targets (paper)", ["agent.n_step=1"]),
    "n_step_5": ("5-step TD targets", ["agent.n_step=5"]),
    "layer_norm": ("layer norm in the critics", ["agent.critic_layer_norm=true"]),
    "paper_widths": ("the paper's networks: actor 4 × 256, critics (256, 256, 256, 128)",
                     ["agent.actor_hidden=[256,256,256,256]",
                      "agent.critic_hidden=[256,256,256,128]"]),
    "width_256": ("actor and critics 2 × 256",
                  ["agent.actor_hidden=[256,256]", "agent.critic_hidden=[256,256]"]),
    "u_4": ("4 updates per iteration", ["train.updates_per_iter=4"]),
    "u_8": ("8 updates per iteration", ["train.updates_per_iter=8"]),
    "u_32": ("32 updates per iteration", ["train.updates_per_iter=32"]),
    "batch_256": ("the paper's batch 256", ["agent.batch_size=256"]),
    "batch_512": ("batch 512", ["agent.batch_size=512"]),
    "warmup_2000": ("warm-up 2000 transitions (default 5000)", ["train.warmup_steps=2000"]),
    "paper_lr": ("the paper's learning rates: actor 1e-3, critic 1e-4",
                 ["agent.actor_lr=1e-3", "agent.critic_lr=1e-4"]),
    "tuned_lr": ("configs/tuned.yaml's actor learning rate 1e-4",
                 ["agent.actor_lr=1e-4"]),
    "paper_reward": ("the paper's reward and ζ: no progress shaping, no Δz",
                     ["env.rewards.kind=paper", "env.obs_target_height=false"]),
    "shaping_gamma": ("progress shaping with γ_s matched to the agent's γ (0.98)",
                      ["env.rewards.progress_gamma=0.98"]),
    "select_every_10": ("half as many validations (every 10 chunks)",
                        ["train.select_every=10"]),
    "target_actor": ("validate the target actor too", ["train.select_target=true"]),
    "select_100": ("100 validation trials (eval_trials), not 200",
                   ["train.select_trials=0"]),
    "old_selection": ("the selection of train.yaml: every 10 chunks from the start, 100 "
                      "trials, online and target actor",
                      ["train.select_from=0", "train.select_every=10",
                       "train.select_trials=0", "train.select_target=true"]),
    "budget_160k": ("an env-step budget of 160k, not 192k", ["train.max_env_steps=160000"]),
    "budget_176k": ("an env-step budget of 176k, not 192k", ["train.max_env_steps=176000"]),
}


#: The default set: the levers the recipe's lines stand for (``--variants all``: every one).
CORE = ("recipe", "n_step_1", "layer_norm", "paper_widths", "u_8", "batch_256",
        "tuned_lr", "paper_reward", "old_selection", "budget_176k")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", default="fast_cpu",
                   help=f"the recipe: {', '.join(bench_learn.RECIPES)} or a YAML path")
    p.add_argument("--variants", type=common.str_list, default=list(CORE),
                   help=f"comma-separated, of: {', '.join(VARIANTS)}; or all "
                   f"(default: {','.join(CORE)})")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--seed0", type=int, default=0)
    p.add_argument("--scene", default="urban")
    p.add_argument("--obs", default="sensors", choices=("sensors", "depth"))
    p.add_argument("--max-s", type=float, default=None,
                   help="kill a run after this many seconds (no final evaluation)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="overrides applied to every variant (after its own)")
    p.add_argument("--no-compile-cache", action="store_true",
                   help="every run compiles afresh (default: the persistent cache)")
    p.add_argument("--runs-dir", type=Path, default=None)
    p.add_argument("--out", type=Path, default=None,
                   help="JSON (default benchmarks/results/ablate_fast_<device>.json)")
    args = p.parse_args(argv)
    if args.variants == ["all"]:
        args.variants = list(VARIANTS)
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"ablate_fast: unknown variant {unknown[0]!r} (known: "
                         f"{', '.join(VARIANTS)})")
    if args.seeds < 1:
        raise SystemExit("ablate_fast: --seeds must be >= 1")
    config = bench_learn.recipe_path(args.base)
    env = common.print_environment(f"ablation of {args.base} (ablate_fast)")
    out = args.out or common.default_json_path("ablate_fast")
    runs_dir = args.runs_dir or Path(tempfile.mkdtemp(prefix="uavjax-ablate-"))
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    variants = {}
    for name in args.variants:
        what, overrides = VARIANTS[name]
        runs = []
        for seed in seeds:
            run_dir = runs_dir / f"{name}-s{seed}"
            print(f"# {name} seed {seed}: {run_dir}", flush=True)
            run = bench_learn.run_one(config, seed, run_dir, scene=args.scene,
                                      obs=args.obs, overrides=[*overrides, *args.set],
                                      max_s=args.max_s,
                                      compile_cache=not args.no_compile_cache)
            rates = [pt["updates_per_s"] for pt in run["points"][1:]
                     if pt.get("updates_per_s")]
            run["updates_per_s"] = statistics.median(rates) if rates else None
            sr = run["eval"]["sr"] if run["eval"] else None
            print(f"#   {run['total_s']:.0f} s, final eval SR {sr}", flush=True)
            runs.append(run)
        variants[name] = {"what": what, "overrides": overrides, "runs": runs,
                          "summary": bench_learn.summarise(runs)}
    data = {"benchmark": "ablate_fast", "base": args.base,
            "base_config": None if config is None else str(config),
            "scene": args.scene, "obs": args.obs, "device": env["device"],
            "levels": list(bench_learn.LEVELS), "seeds": seeds, "overrides": args.set,
            "max_s": args.max_s, "compile_cache": not args.no_compile_cache,
            "variants": variants, "environment": env,
            "command": common.command_line(__file__, argv)}
    common.write_json(out, data)
    print(table(data))
    print(f"# wrote {out}; runs in {runs_dir}")
    return 0


def table(data) -> str:
    """Markdown: per variant the time and env steps to SR 0.9 and 0.95, median [min,
    max] over seeds (n/seeds when not all reached it), final SR and updates/s."""
    fmt = bench_learn._fmt_spread
    head = ["variant", "changes", "time to 0.9 (s)", "env steps to 0.9",
            "time to 0.95 (s)", "env steps to 0.95", "final eval SR", "updates/s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, v in data["variants"].items():
        s, n = v["summary"], v["summary"]["seeds"]
        row = [f"`{name}`", v["what"]]
        for level in ("0.9", "0.95"):
            t = s["to"][level]
            row += [fmt(t["t_s"], t["reached"], n, ".0f"),
                    fmt(t["env_steps"], t["reached"], n, "k")]
        row.append(fmt(s["eval_sr"], s["eval_runs"], n, ".2f"))
        rates = [r["updates_per_s"] for r in v["runs"] if r.get("updates_per_s")]
        row.append(f"{statistics.median(rates):.0f}" if rates else "—")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.stdout.reconfigure(line_buffering=True)  # progress lines as they come
    raise SystemExit(main())
