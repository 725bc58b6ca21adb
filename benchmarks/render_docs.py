"""Renders every results table of the docs from committed JSON; ``--check`` fails on drift.

    python benchmarks/render_docs.py            # rewrite the generated blocks in place
    python benchmarks/render_docs.py --check    # exit 1, with a diff, if any block differs
    python benchmarks/render_docs.py --list     # the blocks, their sources, where they sit

A generated block in README.md, benchmarks/README.md, docs/RESULTS.md or docs/quadrotor.md (``DOCS``)::

    <!-- render:NAME -->
    ... written by this script: edit the JSON or the block's function, never this ...
    <!-- /render:NAME -->

NAME is a function registered here with ``@block("NAME", "path/of/source.json", ...)``:
it receives ``{path: parsed JSON}`` of its sources (paths relative to the repository
root) and returns Markdown. Every source must carry a ``provenance`` record — commit,
device, versions, date, command (``_common.provenance``, which ``_common.write_json``
stamps on every benchmark JSON) — and each block ends with a caption naming them. A
field filled in afterwards (JSON written before the stamp existed) is listed under
``provenance.filled`` with where it came from, and the caption says so.

Adding a table: write the function, register it, put the two markers in a document, run
the script. A block placed nowhere, a marker without its function, or a source without
provenance is an error, so nothing goes stale quietly. CI runs ``--check``.

Why here and not in the package: this renders *this repository's* documents from *its*
committed results; it is a development tool beside the benchmark scripts that write
those results (and imports point down: it uses ``uavjax.stats`` and
``uavjax.evaluation``, nothing imports it). How a study's table row is computed from
per-trial records is library code (``uavjax.evaluation.model_row``), so a study report
and these docs compute it the same way.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

from uavjax import evaluation  # noqa: E402
from uavjax.files import write_atomic  # noqa: E402
from uavjax.study.tables import (  # noqa: E402
    TrialRecordError,
    load_trial_records,
    study_tables,
)
from uavjax.tables import (  # noqa: E402
    across_seeds,
    comparison_line,
    metric_cell,
    num,
    sr_wilson,
    table,
)

ROOT = Path(__file__).resolve().parent.parent
#: The documents whose blocks are rendered (repository-relative).
DOCS = ("README.md", "benchmarks/README.md", "docs/RESULTS.md", "docs/quadrotor.md")
#: What every source's ``provenance`` must hold.
PROVENANCE_FIELDS = ("commit", "device", "versions", "date", "command")

_MARKER = re.compile(
    r"<!-- render:(?P<name>[a-z0-9_]+) -->\n(?P<body>.*?)<!-- /render:(?P=name) -->",
    re.S,
)
_OPEN = re.compile(r"<!-- render:([a-z0-9_]+) -->")
_CLOSE = re.compile(r"<!-- /render:([a-z0-9_]+) -->")


class RenderError(Exception):
    """A document, block or source that cannot be rendered; the message names it."""


class Block(NamedTuple):
    """A generated block: its sources and ``render({path: json}) -> Markdown``."""

    name: str
    sources: tuple[str, ...]
    render: Callable[[Mapping[str, Any]], str]


#: The registry: block name -> Block.
BLOCKS: dict[str, Block] = {}


def block(name: str, *sources: str) -> Callable:
    """Registers ``fn(data: {path: json}) -> str`` as the block ``name``."""

    def register(fn: Callable[[Mapping[str, Any]], str]) -> Callable:
        if name in BLOCKS:
            raise RenderError(f"block {name!r} registered twice")
        BLOCKS[name] = Block(name, tuple(sources), fn)
        return fn

    return register


# --------------------------------------------------------------------- provenance --


def provenance(data: Mapping[str, Any], path: str) -> dict[str, Any]:
    """The ``provenance`` record of a source; RenderError naming what is missing.

    A field may be null only where ``filled`` says why (e.g. a commit never recorded).
    """
    prov = data.get("provenance") if isinstance(data, Mapping) else None
    if not isinstance(prov, Mapping):
        raise RenderError(f"{path}: no 'provenance' record (commit, device, versions, "
                          "date, command)")
    filled = prov.get("filled") or {}
    for field in PROVENANCE_FIELDS:
        if field not in prov:
            raise RenderError(f"{path}: provenance lacks '{field}'")
        if prov[field] in (None, "", [], {}) and field not in filled:
            raise RenderError(f"{path}: provenance '{field}' is empty and "
                              "'filled' does not say why")
    return dict(prov)


def _as_list(x: Any) -> list[Any]:
    return list(x) if isinstance(x, list | tuple) else [x]


def caption(path: str, prov: Mapping[str, Any]) -> str:
    """One line naming the source and its provenance (and what was filled in later)."""
    versions = prov.get("versions") or {}
    vtext = ", ".join(f"{k} {v}" for k, v in versions.items()) or "versions not recorded"
    commits = prov.get("commit")
    ctext = ("commit not recorded" if commits is None
             else "uavjax " + ", ".join(str(c) for c in _as_list(commits)))
    if prov.get("uncommitted"):
        ctext += " + uncommitted " + ", ".join(prov["uncommitted"])
    dates = _as_list(prov.get("date"))
    dtext = ("date not recorded" if dates == [None]
             else " – ".join(dict.fromkeys(str(d)[:10] for d in dates)))
    cmds = [c for c in _as_list(prov.get("command")) if c]
    cmd = "; ".join(f"`{c}`" for c in cmds) or "command not recorded"
    line = (f"<sub>Source: `{path}` · {ctext} · {prov.get('device')} · {vtext} · "
            f"{dtext} · {cmd}.")
    filled = prov.get("filled") or {}
    if filled:
        line += " Filled in afterwards: " + "; ".join(
            f"{k} — {v}" for k, v in filled.items()) + "."
    return line + "</sub>"


def captions(data: Mapping[str, Any]) -> str:
    return "\n\n".join(caption(p, provenance(d, p)) for p, d in data.items())


# --------------------------------------------------------------------- formatting --


def rate(x: float | None) -> str:
    return "—" if x is None else common.fmt_rate(x)


def sample_sd(values: Sequence[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else math.nan


def mean_sd(values: Sequence[float], digits: int = 3) -> str:
    """``mean ± sample sd`` (the sd with n − 1; the caption or header says so)."""
    return f"{np.mean(values):.{digits}f} ± {sample_sd(values):.{digits}f}"


def load(path: str) -> Any:
    full = ROOT / path
    if not full.is_file():
        raise RenderError(f"{path}: no such file")
    try:
        return json.loads(full.read_text())
    except json.JSONDecodeError as e:
        raise RenderError(f"{path}: not JSON ({e})") from None


# ---------------------------------------------------------------- rendering docs --


def render_block(b: Block) -> str:
    data = {p: load(p) for p in b.sources}
    for p, d in data.items():
        provenance(d, p)
    body = b.render(data).strip("\n")
    return body + "\n"


def render_text(text: str, doc: str, rendered: dict[str, str],
                used: set[str] | None = None) -> str:
    """``text`` with every block's body replaced; RenderError for a bad marker."""
    opens, closes = _OPEN.findall(text), _CLOSE.findall(text)
    if sorted(opens) != sorted(closes):
        raise RenderError(f"{doc}: unbalanced render markers (open {sorted(opens)}, "
                          f"close {sorted(closes)})")

    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in BLOCKS:
            raise RenderError(f"{doc}: no block named {name!r} (known: "
                              f"{', '.join(sorted(BLOCKS))})")
        if used is not None:
            used.add(name)
        if name not in rendered:
            rendered[name] = render_block(BLOCKS[name])
        return f"<!-- render:{name} -->\n{rendered[name]}<!-- /render:{name} -->"

    out, n = _MARKER.subn(sub, text)
    if n != len(opens):
        raise RenderError(f"{doc}: a render marker is nested or malformed")
    return out


def render_all(root: Path = ROOT, docs: Sequence[str] = DOCS) -> dict[str, tuple[str,
                                                                               str]]:
    """``{doc: (current text, rendered text)}``; RenderError on any problem."""
    rendered: dict[str, str] = {}
    used: set[str] = set()
    out = {}
    for doc in docs:
        path = root / doc
        if not path.is_file():
            raise RenderError(f"{doc}: no such document")
        text = path.read_text()
        out[doc] = (text, render_text(text, doc, rendered, used))
    unused = sorted(set(BLOCKS) - used)
    if unused:
        raise RenderError(f"blocks placed in no document: {', '.join(unused)}")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true",
                   help="change nothing; exit 1 if a rendered block differs")
    p.add_argument("--list", action="store_true", help="list the blocks and exit")
    args = p.parse_args(argv)
    if args.list:
        for b in BLOCKS.values():
            print(f"{b.name}: {', '.join(b.sources)}")
        return 0
    try:
        docs = render_all()
    except RenderError as e:
        print(f"render_docs: {e}", file=sys.stderr)
        return 2
    stale = [d for d, (old, new) in docs.items() if old != new]
    if args.check:
        for d in stale:
            old, new = docs[d]
            sys.stdout.writelines(difflib.unified_diff(
                old.splitlines(True), new.splitlines(True), f"{d} (committed)",
                f"{d} (rendered from JSON)"))
        if stale:
            print(f"render_docs: rendered blocks of {', '.join(stale)} differ from "
                  "their JSON (a hand edit, or a JSON or block changed without "
                  "rendering); run python benchmarks/render_docs.py and commit",
                  file=sys.stderr)
            return 1
        print(f"render_docs: {len(BLOCKS)} blocks in {len(docs)} documents match "
              "their JSON")
        return 0
    for d in stale:
        write_atomic(ROOT / d, docs[d][1])
        print(f"rendered {d}")
    return 0


# ========================================================================= blocks ==
# Each block: a function of {path: json} -> Markdown, ending with its captions.

RESULTS = "benchmarks/results"


@block("raycast_cpu", f"{RESULTS}/raycast_cpu.json")
def _raycast_cpu(data):
    (path, d), = data.items()
    methods = ("default", "nearby", "brute-scan", "brute-bcast", "mjx.ray")
    rays = {"sensors": 12, "depth": 2304}
    parts = []
    for sweep, key in (("obstacles", "boxes"), ("batch", "origins")):
        res = [r for r in d["results"] if r["sweep"] == sweep]
        points = sorted({(r["layout"], r["boxes"], r["origins"]) for r in res},
                        key=lambda p: (p[0] != "sensors", p[1], p[2]))
        rows = []
        for layout, k, n in points:
            by = {r["method"]: r for r in res
                  if (r["layout"], r["boxes"], r["origins"]) == (layout, k, n)}
            ratio = (f"{by['default']['rays_per_s'] / by['mjx.ray']['rays_per_s']:.0f}×"
                     if "default" in by and "mjx.ray" in by else "—")
            rows.append([layout, k if sweep == "obstacles" else n,
                         f"{n} × {rays[layout]}",
                         *[rate(by[m]["rays_per_s"]) if m in by else "—"
                           for m in methods], ratio,
                         num(by["nearby"]["overflow_rate"], 3) if "nearby" in by
                         else "—",
                         num(by["default"]["compile_s"]) if "default" in by else "—"])
        parts.append(table(["layout", key, "origins × rays", *methods,
                            "default / mjx", "nearby overflow", "compile default (s)"],
                           rows, "lrr" + "r" * (len(methods) + 3)))
    t = d["summary"]["targets_met"]
    parts.append(
        f"Targets of this run (`summary` in the JSON): default ≥ 10 × `mjx.ray` per ray "
        f"— slowest default / mjx ratio {t['min_default_speedup_vs_mjx']:.1f}× "
        f"({'met' if t['speedup_ok'] else 'missed'}); depth layout 64 → 1024 boxes "
        f"≤ 2× cost — {t['depth_scaling_64_to_1024']:.2f}× "
        f"({'met' if t['scaling_ok'] else 'missed'}).")
    parts.append(captions(data))
    return "\n\n".join(parts)


@block("env_overhead_cpu", f"{RESULTS}/env_classifier_inputs_cpu.json")
def _env_overhead_cpu(data):
    (path, d), = data.items()
    labels = {"old": "4aba573 (before the bearing range)", "new": "3c81f3a, baseline env",
              "newclf": "3c81f3a, classifier inputs (a -H env)"}
    rows = []
    for kind, label in labels.items():
        runs = [d["runs"][f"{kind}_{i}"] for i in (1, 2)]
        cells = []
        for n in (1024, 4096):
            rs = [next(r for r in run["rows"] if r["num_envs"] == n) for run in runs]
            cells += [" / ".join(rate(r["env_steps_per_s"]) for r in rs),
                      " / ".join(f"{r['ratio']:.2f}" for r in rs)]
        rows.append([label, *cells])
    worst = max(r["ratio"] for run in d["runs"].values() for r in run["rows"]
                if r["num_envs"] == 4096)
    return "\n\n".join([
        table(["env (sensors, point mass, urban)", "1024 envs: env steps/s",
               "env / bare", "4096 envs: env steps/s", "env / bare"], rows, "lrrrr"),
        "Two interleaved runs each (first / second); *env / bare* is the env step's "
        "time over bare `mjx.step` × sub-steps of the same MJX model, timed in turns "
        "within one call. Target ≤ 1.5 × at 4096 envs: the largest ratio of the six "
        f"runs there is {worst:.2f} ({'met' if worst <= 1.5 else 'missed'}).",
        captions(data)])


@block("env_gpu", f"{RESULTS}/env_gpu.json")
def _env_gpu(data):
    (path, d), = data.items()
    rows = [[r["mode"], r["dynamics"], r["num_envs"], rate(r["env_steps_per_s"]),
             rate(r["bare_steps_per_s"]), f"{r['ratio']:.2f}",
             f"{r['env_compile_s']:.1f}"] for r in d["rows"]]
    parts = [table(["obs", "dynamics", "N", "env steps/s", "bare steps/s", "env / bare",
                    "compile env (s)"], rows, "llrrrrr")]
    skipped = sorted({s["num_envs"] for s in d.get("skipped", [])})
    if skipped:
        parts.append(f"Not timed in this call (`--max-seconds` estimate): N = "
                     f"{', '.join(map(str, skipped))}.")
    n = d["breakdown"][0]["num_envs"]
    rows = [[("&nbsp;&nbsp;" if b["sub"] else "") + b["piece"],
             f"{b['wall_s'] * 1e3:.2f}", f"{b['x_bare']:.2f}", b["what"]]
            for b in d["breakdown"]]
    parts.append(f"Pieces of the step at {n} envs, each jitted alone (median wall ms):")
    parts.append(table(["piece", "ms", "× bare", "what"], rows, "lrrl"))
    rows = [[a["what"], f"{a['step_s'] * 1e3:.2f}", f"{a['x_bare']:.2f}"]
            for a in d["ablations"]]
    parts.append(f"The whole step at {n} envs with pieces replaced by stubs:")
    parts.append(table(["step", "ms", "× bare"], rows, "lrr"))
    parts.append(captions(data))
    return "\n\n".join(parts)


@block("train_validation_cpu", f"{RESULTS}/train_validation_cpu.json")
def _train_validation_cpu(data):
    (path, d), = data.items()
    v, u = d["reference_validation"], d["reference_update"]
    rows = [[r["num_envs"], r["updates_per_iter"], rate(r["env_steps_per_s"]),
             num(r["updates_per_s"], 1)] for r in d["rows"]]
    return "\n\n".join([
        f"- One validation ({v['trials']} trials × {v['max_steps']} steps, rollout and "
        f"host summary): **{v['validation_s']:.2f} s** median; the first call, with "
        f"its compile, {v['first_call_s']:.1f} s.",
        f"- One jitted TD3 update (batch {u['batch_size']}): "
        f"{u['update_s'] * 1e3:.1f} ms.",
        table(["N", "U", "env steps/s", "updates/s"], rows, "rrrr"),
        captions(data)])


def _train_rows(rows):
    out = []
    for r in rows:
        upd = ""
        if r.get("update_in_chunk_s") is not None:
            upd = (f"{r['update_in_chunk_s'] * 1e3:.1f} "
                   f"({r['update_in_chunk_cpu_s'] * 1e3:.1f})")
        out.append([r["num_envs"], r["updates_per_iter"], rate(r["env_steps_per_s"]),
                    num(r["updates_per_s"], 1), num(r["chunk_s"]), upd,
                    f"{r['share_of_iterations_with_a_reset']:.0%}",
                    f"{r['compile_s']:.0f}", f"{r['load_average'][0]:.1f}"])
    return table(["N", "U", "env steps/s", "updates/s", "chunk (s)",
                  "ms / update in chunk: wall (CPU)", "iterations with a reset",
                  "compile (s)", "load (1 min)"], out, "rrrrrrrrr")


def _reference_update(u):
    return (f"Reference, same file: one jitted `agent.update` ({u['algo'].upper()}, "
            f"actor {u['actor_hidden']}, {u['num_critics']} critics "
            f"{u['critic_hidden']}, batch {u['batch_size']}, obs {u['obs_size']}): "
            f"**{u['update_s'] * 1e3:.1f} ms** ({u['updates_per_s']:.0f} updates/s), "
            f"compile {u['compile_s']:.1f} s.")


@block("train_cpu", f"{RESULTS}/train_cpu.json")
def _train_cpu(data):
    (path, d), = data.items()
    return "\n\n".join([_train_rows(d["rows"]), _reference_update(d["reference_update"]),
                        captions(data)])


@block("train_u16_cpu", f"{RESULTS}/train_u16_recheck_cpu.json")
def _train_u16_cpu(data):
    (path, d), = data.items()
    return "\n\n".join([_train_rows(d["rows"]), _reference_update(d["reference_update"]),
                        captions(data)])


@block("end_to_end_cpu", f"{RESULTS}/end_to_end_cpu.json",
       f"{RESULTS}/end_to_end_u0_cpu.json")
def _end_to_end_cpu(data):
    rows, by = [], {}
    for d in data.values():
        for r in d["rows"]:
            by[(r["mode"], r["updates_per_iter"])] = r
            rows.append([{"frozen": "frozen encoder", "end_to_end": "end to end"}[
                r["mode"]], r["updates_per_iter"], rate(r["env_steps_per_s"]),
                num(r["updates_per_s"], 1) if r["updates_per_iter"] else "—",
                f"{r['chunk_s']:.2f} ({r['times']['wall_min_s']:.2f})",
                f"{r['iteration_cpu_s']:.3f}", r["replay_row_bytes"],
                f"{r['compile_s']:.0f} s"])
    f8, e8 = by[("frozen", 8)], by[("end_to_end", 8)]
    return "\n\n".join([
        table(["mode", "U", "env steps/s", "updates/s", "wall s / chunk (min)",
               "CPU s / iteration", "replay bytes / row", "compile"], rows,
              "lrrrrrrr"),
        f"At U = 8, end to end steps the envs {f8['env_steps_per_s'] / e8['env_steps_per_s']:.0f}× "
        f"slower than the frozen encoder in wall time, "
        f"{e8['iteration_cpu_s'] / f8['iteration_cpu_s']:.0f}× in CPU time per "
        "iteration (one run each).",
        captions(data)])


def _scale_rows(d, gpu):
    by = {}
    for r in d["rows"]:
        by.setdefault((r["num_envs"], r["devices"]), {})[r["kind"]] = r
    rows = []
    for (n, dev), kinds in sorted(by.items()):
        e, t = kinds.get("env"), kinds.get("train")
        row = [n, dev, t["updates_per_iter"] if t else "—",
               rate(e["env_steps_per_s"]) if e else "—",
               rate(t["env_steps_per_s"]) if t else "—",
               num(t["updates_per_s"], 1) if t else "—"]
        if gpu:
            row.append(f"{e['compile_s']:.1f} / {t['compile_s']:.1f}" if e and t
                       else "—")
        else:
            row.append(f"{e['load_average'][0]:.1f} / {t['load_average'][0]:.1f}"
                       if e and t else "—")
        rows.append(row)
    last = "compile env / train (s)" if gpu else "load (1 min): env / train"
    return table(["N", "D", "U", "env steps/s (env only)", "training env steps/s",
                  "training updates/s", last], rows, "rrrrrrr")


@block("scale_cpu", f"{RESULTS}/scale_cpu2.json")
def _scale_cpu(data):
    (path, d), = data.items()
    return "\n\n".join([_scale_rows(d, gpu=False), captions(data)])


@block("scale_gpu", f"{RESULTS}/scale_gpu.json")
def _scale_gpu(data):
    (path, d), = data.items()
    return "\n\n".join([_scale_rows(d, gpu=True), captions(data)])


_SIDES = {"pybullet": "PyBullet env (rayTestBatch, Python loop)",
          "uavjax": "uavjax `batch_env` (jitted `lax.scan`)",
          "uavjax-gymnasium": "uavjax via gymnasium adapter (Python loop)"}


def _peers_env(env_rows, pybullet_rows):
    base = {r["mode"]: r["env_steps_per_s"] for r in pybullet_rows
            if r["side"] == "pybullet"}
    rows = []
    for r in env_rows:
        ratio = r["env_steps_per_s"] / base[r["mode"]] if r["mode"] in base else None
        rows.append([_SIDES[r["side"]], r["mode"], r["num_envs"],
                     rate(r["env_steps_per_s"]),
                     "—" if ratio is None else
                     f"{ratio:.1f}" if ratio < 100 else f"{ratio:.0f}"])
    return table(["what", "mode", "envs", "env steps/s (median)", "× PyBullet"], rows,
                 "llrrr")


def _peers_aim(env_rows, pybullet_rows, n: int = 4096, aim: float = 100.0) -> str:
    base = {r["mode"]: r["env_steps_per_s"] for r in pybullet_rows
            if r["side"] == "pybullet"}
    parts = []
    for r in env_rows:
        if r["side"] == "uavjax" and r["num_envs"] == n and r["mode"] in base:
            x = r["env_steps_per_s"] / base[r["mode"]]
            parts.append(f"{r['mode']} {x:.1f}× ({'met' if x >= aim else 'missed'})")
    return (f"Aim ≥ {aim:.0f} × the PyBullet env at {n} envs (`batch_env`): "
            + ", ".join(parts) + ".")


@block("peers_cpu", f"{RESULTS}/peers_cpu.json")
def _peers_cpu(data):
    (path, d), = data.items()
    parts = [_peers_env(d["env"], d["env"]), _peers_aim(d["env"], d["env"])]
    tr = d["train"]
    rows = []
    for side, label in (("sb3", "stable-baselines3 TD3 (CPU PyTorch, "
                                f"{tr['sb3'].get('torch_threads', '?')} thread) on the "
                                "adapter"),
                        ("uavjax", "`uavjax.train` (first chunk with its compile "
                                   "included in the wall time)")):
        r = tr[side]
        reach = r["reached"]
        rows.append([label, rate(r["env_steps_per_s"]), num(r["updates_per_s"], 1),
                     f"{reach['train_s']:.0f} s ({reach['env_steps'] / 1e3:.1f} k "
                     "steps)",
                     sr_wilson(round(reach["sr"] * reach["trials"]), reach["trials"]),
                     f"{r['env_steps_per_s'] / tr['sb3']['env_steps_per_s']:.2f}"])
    parts.append(table(["trainer (urban, sensors, TD3, 64 envs, U = 8)", "env steps/s",
                        "updates/s", f"to SR ≥ {d['args']['target_sr']} (train wall, "
                        "env steps)", f"SR then [95 % Wilson, "
                        f"{tr['sb3']['reached']['trials']} trials]",
                        "env steps/s ÷ SB3's"], rows, "lrrrrr"))
    curves = []
    for side in ("sb3", "uavjax"):
        pts = ", ".join(f"{e['env_steps'] / 1e3:.1f} k: {e['sr']:.2f}"
                        for e in tr[side]["evals"])
        curves.append(f"{'SB3' if side == 'sb3' else 'uavjax'} {pts}")
    ratio = tr["uavjax"]["env_steps_per_s"] / tr["sb3"]["env_steps_per_s"]
    parts.append(f"Training aim ≥ 20 × SB3's env steps/s: {ratio:.2f}× "
                 f"({'met' if ratio >= 20 else 'missed'}).")
    parts.append("SR on the fixed trials along the way (env steps: SR): "
                 + "; ".join(curves) + ". One training run each: a throughput "
                 "measurement, not a learning comparison.")
    parts.append(captions(data))
    return "\n\n".join(parts)


@block("peers_gpu", f"{RESULTS}/peers_gpu.json", f"{RESULTS}/peers_cpu.json")
def _peers_gpu(data):
    gpu, cpu = data[f"{RESULTS}/peers_gpu.json"], data[f"{RESULTS}/peers_cpu.json"]
    return "\n\n".join([
        _peers_env(gpu["env"], cpu["env"]), _peers_aim(gpu["env"], cpu["env"]),
        "× PyBullet: against the PyBullet env on the CPU (`peers_cpu.json`; PyBullet "
        "is not installed on the GPU machine), so it compares two machines.",
        captions(data)])


def _classifier_rows(d, inputs):
    rows = {}
    for r in d["rows"]:
        f1 = [s["f1"] for s in r["splits"]]
        rows[(r["lookahead"], r.get("inputs", "recorded"))] = (
            f"{np.mean(f1):.3f} ± {sample_sd(f1):.3f}")
    return rows


@block("classifier_bearing", f"{RESULTS}/classifier_bearing_td3_cpu.json",
       f"{RESULTS}/classifier_bearing_ddpg_cpu.json",
       f"{RESULTS}/classifier_bearing_depth_td3_cpu.json")
def _classifier_bearing(data):
    names = {"classifier_bearing_td3_cpu": "sensors, TD3 baseline",
             "classifier_bearing_ddpg_cpu": "sensors, DDPG baseline",
             "classifier_bearing_depth_td3_cpu": "depth, TD3 baseline"}
    rows, split0 = [], []
    for path, d in data.items():
        name = names[Path(path).stem]
        f1 = _classifier_rows(d, True)
        rows.append([name, f1[(25.0, "recorded")], f1[(25.0, "observation")],
                     f1[(40.0, "recorded")], f1[(40.0, "observation")]])
        r = next(r for r in d["rows"]
                 if r["lookahead"] == 25.0 and r.get("inputs") == "recorded")
        s = r["splits"][0]
        split0.append([name, f"{r['avoidance_share']:.3f}", f"{s['f1']:.3f}",
                       f"{s['precision']:.3f}", f"{s['recall']:.3f}",
                       str(s["confusion"])])
    return "\n\n".join([
        table(["dataset (urban, 2000 groups)", "avoidance share",
               "held-out F1, split 0", "precision", "recall",
               "confusion [[TN, FP], [FN, TP]]"], split0, "lrrrrl"),
        "Held-out F1 over 3 splits (mean ± sample sd), with the bearing range "
        "(*recorded*, the default) and without it (*observation*, the paper's "
        "inputs), for the rule at 25 m and at 40 m:",
        table(["dataset", "25 m, recorded", "25 m, observation", "40 m, recorded",
               "40 m, observation"], rows, "lrrrr"),
        captions(data)])


def _reach(cell):
    first, stays = cell
    return "—" if first is None else f"{first} / {stays}"


@block("active_labels_bearing", f"{RESULTS}/active_labels_bearing_cpu.json")
def _active_labels_bearing(data):
    (path, d), = data.items()
    counts = d["results"][0]["counts"]
    show = [c for c in (20, 100, 180, 320, 480, 700, 1100, 1500) if c in counts]
    rows = []
    keys = list(d["summary"]["random"]["reach"])
    for order in ("random", "active"):
        s = d["summary"][order]
        curve = ", ".join(f"{s['mean_f1'][counts.index(c)]:.2f}" for c in show)
        rows.append([order, *[_reach(s["reach"][k]) for k in keys], curve])
    return "\n\n".join([
        table(["order", *keys, f"mean F1 at {', '.join(map(str, show))} labels"], rows,
              "l" + "r" * len(keys) + "l"),
        "Labels needed on the mean curve over 3 splits: *first reached / and stays to "
        "the end*; F1 held out on 20 % of the episodes.",
        captions(data)])


def _model_name(run: Mapping[str, Any]) -> str:
    h = "-H" if run.get("avoidance", "none") != "none" else ""
    obs = "distance sensor" if run.get("obs") == "sensors" else run.get("obs")
    return f"{run['algo'].upper()}{h} ({obs})"


def runs_table(runs: Mapping[str, Mapping[str, Any]]) -> str:
    """Training runs' evaluations (``eval.json`` records), per model across seeds.

    ``runs``: ``{name: eval.json + "seed"}`` (a name ending ``_s<seed>`` gives the seed
    when the record has none; ``"trials"`` defaults to 100 for records that lack it).
    Each -H model is compared with its plain counterpart when both are present (paired
    by seed where their seeds agree).
    """
    models: dict[str, dict[str, dict]] = {}
    for name, run in runs.items():
        seed = run.get("seed")
        seed = str(seed if seed is not None else name.rsplit("_s", 1)[1])
        models.setdefault(_model_name(run), {})[seed] = evaluation.seed_summary(
            {"trials": 100, **run})
    rows, rowdata = [], {}
    for model, per_seed in models.items():
        row = rowdata[model] = evaluation.model_row(per_seed)
        per = " / ".join(sr_wilson(row["per_seed"][s]["successes"],
                                   row["per_seed"][s]["trials"]) for s in row["seeds"])
        srs = [row["per_seed"][s]["sr"] for s in row["seeds"]]
        rows.append([model, ", ".join(row["seeds"]), per, across_seeds(srs),
                     metric_cell(row, "weighted_ass"),
                     metric_cell(row, "mean_steps_success"),
                     num(row["collision_rate"]["mean"])])
    parts = [table(["model", "seeds", "SR [95 % Wilson] per seed",
                    "SR across seeds: mean [95 % t], sample sd",
                    "weighted ASS: mean [95 % t]", "mean steps, successes [95 % t]",
                    "collision (mean)"], rows)]
    lines = []
    for model, row in rowdata.items():
        if "-H (" in model:
            base = model.replace("-H (", " (")
            if base in rowdata:
                lines.append(comparison_line(model, base, evaluation.compare_rows(
                    row, rowdata[base], "sr")))
    parts.append("\n".join(lines))
    return "\n\n".join(p for p in parts if p)


@block("hitl_summary", f"{RESULTS}/classifier_bearing_td3_cpu.json",
       f"{RESULTS}/classifier_bearing_ddpg_cpu.json",
       f"{RESULTS}/classifier_bearing_depth_td3_cpu.json",
       f"{RESULTS}/active_labels_bearing_cpu.json")
def _hitl_summary(data):
    names = {"classifier_bearing_td3_cpu": "sensors, TD3 baseline",
             "classifier_bearing_ddpg_cpu": "sensors, DDPG baseline",
             "classifier_bearing_depth_td3_cpu": "depth, TD3 baseline"}
    f1s = []
    for path, d in data.items():
        if Path(path).stem in names:
            r = next(r for r in d["rows"]
                     if r["lookahead"] == 25.0 and r.get("inputs") == "recorded")
            f1 = [s["f1"] for s in r["splits"]]
            f1s.append(f"**{np.mean(f1):.3f}** ± {sample_sd(f1):.3f} "
                       f"({names[Path(path).stem]})")
    al = data[f"{RESULTS}/active_labels_bearing_cpu.json"]["summary"]
    key = next(k for k in al["active"]["reach"] if k.startswith("F1 ≥ 0.9"))
    return "\n\n".join([
        "- Classifier held-out F1 against the rule (25 m look-ahead; mean ± sample sd "
        "over 3 splits, CPU): " + ", ".join(f1s) + ".",
        f"- Active labelling (`label --active`, the expert as a simulated person): "
        f"{key} with {al['active']['reach'][key][0]} labels; the dataset's order needs "
        f"{al['random']['reach'][key][0]} (the mean curve over 3 splits).",
        captions(data)])


@block("hitl_h100", f"{RESULTS}/hitl_bearing_h100.json")
def _hitl_h100(data):
    (path, d), = data.items()
    return "\n\n".join([
        runs_table(d["runs"]),
        "100 evaluation trials per run. Their weighted ASS predates the fix of SPEC §10 "
        "(it is the successes' mean step count, shown as such) and the runs kept no "
        "per-trial distances. There is no committed record of the baselines they were "
        "compared with, so this table supports no comparison.",
        captions(data)])


@block("classifier_observation", f"{RESULTS}/classifier_cpu.json",
       f"{RESULTS}/classifier_depth_cpu.json")
def _classifier_observation(data):
    sens, depth = (data[f"{RESULTS}/classifier_cpu.json"],
                   data[f"{RESULTS}/classifier_depth_cpu.json"])

    def f1s(d):
        out = {}
        for r in d["rows"]:
            f1 = [s["f1"] for s in r["splits"]]
            out[(r["lookahead"], r["climb"], r["rule"])] = (
                f"{np.mean(f1):.3f} ± {sample_sd(f1):.3f}")
        return out

    a, b = f1s(sens), f1s(depth)
    rows = [[f"{k[0]:.0f}", f"{k[1]:.0f}", k[2], a.get(k, "—"), b.get(k, "—")]
            for k in sorted(set(a) | set(b), key=lambda k: (-k[0], -k[1], k[2]))]
    return "\n\n".join([
        table(["look-ahead (m)", "climb (m)", "rule", "sensors features (tuned TD3 "
               "baseline)", "depth features (TD3 baseline)"], rows, "rrlrr"),
        "Held-out F1, mean ± sample sd over 3 splits, the observation's features only.",
        captions(data)])


@block("classifier_inputs_depth", f"{RESULTS}/classifier_inputs_depth_cpu.json")
def _classifier_inputs_depth(data):
    (path, d), = data.items()
    by = {}
    for r in d["rows"]:
        f1 = [s["f1"] for s in r["splits"]]
        by[(r["lookahead"], r["inputs"])] = f"{np.mean(f1):.3f} ± {sample_sd(f1):.3f}"
    looks = sorted({k[0] for k in by}, reverse=True)
    inputs = ["recorded", "sensors", "sensors+bearing"]
    proxy = d["horizontal_proxy_f1"]
    rows = [[f"{la:.0f}", *[by.get((la, i), "—") for i in inputs],
             f"{proxy[str(la)]:.3f}"] for la in looks]
    return "\n\n".join([
        table(["look-ahead (m)", *inputs, "bound: interpolated reading < look-ahead, "
               "per step"], rows, "rrrrr"),
        "Held-out F1, climb 5 m, *any*, mean ± sample sd over 3 splits.",
        captions(data)])


@block("scene_difficulty", f"{RESULTS}/difficulty_cpu.json")
def _scene_difficulty(data):
    (path, d), = data.items()
    rows = [[r["scene"], r["boxes"], r["cylinders"], f"{r['blocked']:.3f}",
             sr_wilson(round(r["straight_sr"] * r["targets"]), r["targets"], 3)]
            for r in d["rows"]]
    return "\n\n".join([
        table(["scene", "boxes", "trees", "blocked", "straight SR [95 % Wilson]"],
              rows, "lrrrl"),
        f"{d['rows'][0]['targets']} random targets per scene, seed "
        f"{d['rows'][0]['seed']}.",
        captions(data)])


# ------------------------------------------------------------------ the study ------

def study_run_line(study: Mapping[str, Any]) -> str:
    """The stages: how many, their summed wall time, when the last one finished."""
    st = study.get("stages") or {}
    if not st:
        return ""
    jobs = study.get("jobs_this_invocation") or 1
    side = (f"; up to {jobs} ran side by side, so the sum is not the study's wall time"
            if jobs > 1 else "")
    ends = [v["finished"] for v in st.values() if v.get("finished")]
    return (f"Stages: {study.get('stages_done', len(st))} of "
            f"{study.get('stages_total', len(st))} done; their wall times add up to "
            f"{sum(v['wall_s'] for v in st.values()):.0f} s{side}; the last finished "
            f"{max(ends)}.")


def _study_block(path: str, *, with_paper: bool = True):
    def render(data):
        d = data[path]
        try:
            records = load_trial_records((ROOT / path).parent / "trials.jsonl")
        except TrialRecordError as e:
            raise RenderError(str(e)) from None
        parts = [study_tables(d, records, with_paper=with_paper), study_run_line(d),
                 captions(data)]
        return "\n\n".join(p for p in parts if p)

    return render


for _name, _path in (("study_h100", "docs/full/study.json"),
                     ("study_h100_urban_3seeds", "docs/full/urban_3seeds/study.json"),
                     ("study_cpu_urban", "docs/cpu_urban/study.json")):
    block(_name, _path)(_study_block(_path))



# Issue 28, time to a good policy. Not registered until their JSON is committed: the
# lead's runs of benchmarks/bench_learn.py, ablate_fast.py and gpu_fast.sh. To turn one
# on: register it (``block(name, *sources)(fn)`` for the names and sources of
# ``PENDING``) and replace its ``<!-- pending: render NAME ... -->`` line in
# benchmarks/README.md by the two markers.
def _learn_table(data):
    import bench_learn

    merged = {"contenders": {name: c for d in data.values()
                             for name, c in d["contenders"].items()}}
    pngs = ", ".join(f"`{Path(p).with_suffix('.png')}`" for p in data)
    return "\n\n".join([bench_learn.table(merged),
                         f"Curves: {pngs} (best validation SR so far against the time "
                         "since launch and against env steps).", captions(data)])


def _ablate_table(data):
    import ablate_fast

    return "\n\n".join([ablate_fast.table(d) for d in data.values()]
                        + [captions(data)])


block("learn_cpu", f"{RESULTS}/learn_fast_cpu.json")(_learn_table)


#: name -> (render function, sources), registered once the sources exist.
PENDING = {
    "ablate_fast_cpu": (_ablate_table, (f"{RESULTS}/ablate_fast_cpu.json",)),
    "learn_sb3_cpu": (_learn_table, (f"{RESULTS}/learn_sb3_cpu.json",)),
    "learn_gpu": (_learn_table, (f"{RESULTS}/learn_fast_gpu.json",
                                 f"{RESULTS}/learn_others_gpu.json")),
}



# Learning grids (benchmarks/learn_grid.py; issues 21, 22, 23). Not registered until
# the lead's run has committed its summary (bash benchmarks/gpu_results.sh NAME, which
# writes $OUT/grid_NAME_gpu.json; on the CPU python benchmarks/learn_grid.py
# benchmarks/grids/NAME.yaml writes benchmarks/results/grid_NAME_cpu.json). To turn one
# on: ``block(name, *sources)(fn)`` for its row of ``GRIDS`` (or the _cpu file) and
# replace its ``<!-- pending: render NAME ... -->`` line in docs/RESULTS.md by the two
# markers.
def _grid_table(data):
    import learn_grid

    return "\n\n".join([*(learn_grid.markdown(d) for d in data.values()),
                         captions(data)])


#: name -> (render function, sources) of the learning grids, registered once they exist.
GRIDS = {f"grid_{g}": (_grid_table, (f"{RESULTS}/grid_{g}_gpu.json",))
         for g in ("traffic_speed", "multi_uav", "quadrotor")}


# Issue 24, "Does the avoidance state help?" (benchmarks/hitl_grid.py). Not registered
# until a summary is committed (bash benchmarks/gpu_hitl_grid.sh SCENE ALGO writes
# $OUT/grid_hitl_SCENE_ALGO_gpu.json; on the CPU python benchmarks/hitl_grid.py --scene
# SCENE --algo ALGO writes benchmarks/results/grid_hitl_SCENE_ALGO_cpu.json). To turn
# one on: ``block(name, *sources)(fn)`` for its row of ``HITL_GRIDS`` (or the _cpu
# file) and replace its ``<!-- pending: render NAME ... -->`` line in docs/RESULTS.md
# by the two markers.
def _hitl_grid(data):
    import hitl_grid

    return "\n\n".join([*(hitl_grid.markdown(d) for d in data.values()),
                         captions(data)])


#: name -> (render function, sources) of issue 24's grids, registered once they exist.
HITL_GRIDS = {f"hitl_{s}_{a}": (_hitl_grid, (f"{RESULTS}/grid_hitl_{s}_{a}_gpu.json",))
              for s in ("urban", "rural", "forest") for a in ("td3", "ddpg")}

block("hitl_urban_td3_cpu", f"{RESULTS}/grid_hitl_urban_td3_cpu.json")(_hitl_grid)


# Several UAVs per world (benchmarks/bench_multi.py); a GPU JSON would get a multi_gpu
# block of its own.
@block("multi_cpu", f"{RESULTS}/multi_cpu.json")
def _multi(data):
    (path, d), = data.items()
    rows = []
    for r in d["rows"]:
        mutual = "—" if r["mutual"] is None else ("on" if r["mutual"] else "off")
        rows.append([r["sweep"].replace("_", " "), r["num_uavs"], r["worlds"], r["uavs"],
                     mutual, rate(r["uav_steps_per_s"]), num(r["compile_s"], 1)])
    return "\n\n".join([table(["sweep", "M", "worlds", "UAVs", "mutual sensing + "
                               "collision", "UAV-steps/s", "compile (s)"], rows),
                        captions(data)])


@block("dynamics_cpu", f"{RESULTS}/dynamics_cpu.json")
def dynamics_table(data):
    """bench_dynamics.py's JSON: env steps/s of each vehicle per N, the quadrotor's
    cost over the point mass, and the trajectory error of its 50 ms sub-step.

    Rendered into docs/quadrotor.md (a GPU JSON would get its own block).
    """
    (path, d), = data.items()
    names = [n for n in ("point_mass", "quadrotor", "quadrotor_fine")
             if any(n in r for r in d["rows"])]
    rows = []
    for r in d["rows"]:
        row = [r["num_envs"]]
        for n in names:
            e = r.get(n)
            row.append(f"{rate(e['env_steps_per_s'])} ({e['substeps']})" if e else "—")
        for n in names[1:]:
            e = r.get(n)
            row.append(f"{e['ratio_to_point_mass']:.2f}×" if e else "—")
        row.append(" / ".join(f"{r[n]['env_compile_s']:.1f}" for n in names if n in r))
        rows.append(row)
    heads = (["N"] + [f"{n} env steps/s (sub-steps)" for n in names]
             + [f"{n} / point mass, step time" for n in names[1:]]
             + ["compile (s)"])
    parts = [table(heads, rows, "r" * len(heads))]
    err = d.get("trajectory_error")
    if err:
        parts.append("Trajectory error against " + err["reference"] + f", over "
                     f"{err['control_steps']} control steps: " + "; ".join(
                         f"{n} ({e['physics_dt']} s sub-step) max position "
                         f"{e['max_pos_err_m']:.3g} m, max velocity "
                         f"{e['max_vel_err_m_s']:.3g} m/s over "
                         f"{e['distance_flown_m']:.0f} m flown"
                         for n, e in err.items() if isinstance(e, dict)) + ".")
    parts.append(captions(data))
    return "\n\n".join(parts)


@block("worlds_cpu", f"{RESULTS}/worlds_cpu.json")
def worlds_table(data):
    """bench_worlds.py's JSON: env steps/s with 0 (static), 32 and 128 moving obstacles,
    each against the static scene at the same N, and the movers' broad-phase overflow."""
    (path, d), = data.items()
    rows = [[r["num_envs"], r["movers"] or "0 (static)", rate(r["env_steps_per_s"]),
             f"{r['ratio_to_static']:.2f}×", f"{r['overflow_share']:.4f}",
             num(r["compile_s"], 1)] for r in d["rows"]]
    heads = ["N", "moving obstacles", "env steps/s", "step time / static",
             f"steps with > {d['mover_capacity']} movers in reach", "compile (s)"]
    return "\n\n".join([table(heads, rows, "rrrrrr"), captions(data)])


# Depth sensing (issue 26; bench_env.py --modes depth, benchmarks/gpu_depth.sh); add the
# tiled and GPU JSON as sources (and a depth_env_gpu block) once they are measured.
@block("depth_env_cpu", f"{RESULTS}/depth_env_before_chunks_cpu.json",
       f"{RESULTS}/depth_env_cpu.json")
def _depth_env(data):
    """Depth env steps/s; with several sources (an A/B in one session), a column names
    each source's commit."""
    rows = []
    several = len(data) > 1
    for d in data.values():
        for r in d["rows"]:
            if r.get("obs", r["mode"]) != "depth":
                continue
            tile = r.get("depth_tile", 0)
            rows.append([r["uavjax_commit"]] * several + [
                f"{tile} × {tile}, {r['depth_tile_capacity']} + "
                f"{r['depth_tile_capacity']} a tile" if tile else "off",
                r["dynamics"], r["num_envs"], rate(r["env_steps_per_s"]),
                rate(r["env_rays_per_s"]), f"{r['ratio']:.2f}",
                num(r["env_compile_s"], 1)])
    heads = ["tiles", "dynamics", "N", "env steps/s", "camera rays/s", "env / bare",
             "compile env (s)"]
    return "\n\n".join([table(["uavjax"] * several + heads, rows,
                               "l" * several + "llrrrrr"), captions(data)])


if __name__ == "__main__":
    sys.exit(main())
