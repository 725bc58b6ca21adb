"""Learning grids: arms × seeds of ``python -m uavjax.train`` runs, resumable, summarised.

An arms file (YAML, ``benchmarks/grids/*.yaml``) names the grid, its seeds, the training
flags every arm shares and each arm's own, optional extra evaluations
(``python -m uavjax.evaluate`` flags such as ``--randomize off``) and a reference arm::

    name: traffic_speed            # the summary's and the render block's name
    title: TD3 on urban_traffic against the traffic's speed
    seeds: 5                       # seeds 0..4, or a list [0, 1, 2]
    reference: speed_0             # an arm, or arm/evaluation (optional)
    comparisons: [[speed_10, speed_5]]   # more pairs [row, reference] (optional)
    train: [--config, configs/fast_cpu.yaml, --scene, urban_traffic]
    evaluations:                   # every arm: name -> evaluate flags (optional)
      nominal: [--randomize, off]
    arms:
      - name: speed_0
        train: ["env.scene.traffic.speed=[0.0, 0.0]"]   # a list, or one string
        evaluations: {}            # the arm's own, over the grid's (optional)

Each run is what a user runs: ``python -m uavjax.train <grid train> <arm train> --seed S
--run-dir RUNS/<arm>/s<S> --no-progress`` (its log beside it, ``s<S>.log``), then per
evaluation ``python -m uavjax.evaluate RUN --out RUN/eval-<name> <flags>``. A run with
an ``eval.json`` (an evaluation with its ``evaluation.json``) is done and skipped; one
killed midway is continued with ``--resume`` (from its own ``config.yaml``: an arm's
flags changed since do not reach a started run; delete its directory to start again).
``--jobs N`` runs N side by side; ``--time-limit S`` interrupts them after S seconds.

The summary JSON (provenance: commit, device, versions, date, command) holds per run its
final evaluation (SR with its 95 % Wilson interval, weighted ASS, mean steps, the failure
rates; with several UAVs per world the UAV–UAV collision rate, the SR of each UAV slot and
the share of worlds where every UAV arrived) and per row (an arm's own evaluation, or
``arm/evaluation``) the numbers across seeds — :func:`uavjax.evaluation.model_row`: the
mean with its 95 % t interval and the sample sd (n − 1) — and the row against the
reference and in each pair of ``comparisons``, paired by seed (:func:`uavjax.stats.compare`
on the seeds both rows have; "better" only when the interval of the difference excludes 0,
a claim only with >= 5 seeds).

    python benchmarks/learn_grid.py benchmarks/grids/traffic_speed.yaml --jobs 8
    python benchmarks/learn_grid.py GRID.yaml --dry-run       # check it, print commands
    python benchmarks/learn_grid.py GRID.yaml --summary-only  # summarise what is done

Bad input (the arms file, a flag of an arm) is a one-line ``error: …`` and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS_DIR, device_slug, write_json  # noqa: E402

from uavjax import evaluation, stats  # noqa: E402
from uavjax.config import ConfigError  # noqa: E402
from uavjax.pipeline.runs import (  # noqa: E402
    CONFIG_FILE,
    EVAL_FILE,
    EVAL_TRIALS_FILE,
)
from uavjax.tables import (  # noqa: E402
    MISSING,
    ci,
    comparison_line,
    metric_cell,
    num,
    sr_cell,
    table,
)

#: Files an extra evaluation writes (``python -m uavjax.evaluate --out``).
EVALUATION_FILE, EVALUATION_TRIALS = "evaluation.json", "trials.jsonl"
#: Flags the grid sets itself, so an arm may not.
RESERVED = ("--seed", "--run-dir", "--resume", "--no-progress")
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
ARM_KEYS = {"name", "train", "evaluations", "label"}
GRID_KEYS = {"name", "title", "description", "seeds", "reference", "comparisons",
             "train", "evaluations", "arms"}


class Arm(NamedTuple):
    """One arm: its name, label, training args (the grid's then its own) and extra
    evaluations ``{name: evaluate args}``."""

    name: str
    label: str
    train: tuple[str, ...]
    evaluations: dict[str, tuple[str, ...]]


class Grid(NamedTuple):
    """A parsed arms file."""

    name: str
    title: str
    description: str
    seeds: tuple[int, ...]
    reference: str | None
    arms: tuple[Arm, ...]
    path: str
    comparisons: tuple[tuple[str, str], ...] = ()

    def pairs(self) -> list[tuple[str, str]]:
        """Every (row, reference) compared: each row against the grid's reference,
        then the explicit ``comparisons`` (each pair once)."""
        out = [(r, self.reference) for a in self.arms for r in row_names(a)
               if self.reference and r != self.reference]
        return out + [p for p in self.comparisons if p not in out]


class Job(NamedTuple):
    """One run of the grid: an arm at a seed, in ``run_dir``."""

    arm: Arm
    seed: int
    run_dir: Path


# ---------------------------------------------------------------------------- arms file


def _args(value: Any, where: str) -> tuple[str, ...]:
    """A list of flags (or one string, split as a shell would) as a tuple of strings."""
    if value is None:
        return ()
    if isinstance(value, str):
        try:
            return tuple(shlex.split(value))
        except ValueError as e:
            raise ConfigError(f"{where}: {e}") from None
    flags = value if isinstance(value, list) else []
    read_as = [v for v in flags if isinstance(v, bool)]
    if read_as:
        raise ConfigError(f"{where}: a flag read as {read_as[0]}: quote it (YAML reads "
                          "on, off, yes, no as true or false)")
    if isinstance(value, list) and all(isinstance(v, (str, int, float)) for v in value):
        return tuple(str(v) for v in value)
    raise ConfigError(f"{where}: must be a list of flags or one string, got "
                      f"{type(value).__name__}")


def _evaluations(value: Any, where: str) -> dict[str, tuple[str, ...]]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: must map an evaluation name to evaluate flags")
    out = {}
    for name, flags in value.items():
        if not isinstance(name, str) or not NAME.match(name):
            raise ConfigError(f"{where}: bad evaluation name {name!r} (letters, "
                              "digits, _ . -)")
        out[name] = _args(flags, f"{where}.{name}")
        if any(f.split("=")[0] == "--out" for f in out[name]):
            raise ConfigError(f"{where}.{name}: --out is set by the grid (the run's "
                              f"eval-{name}/)")
    return out


def _check_reserved(args: Sequence[str], where: str) -> None:
    for a in args:
        if a.split("=")[0] in RESERVED:
            raise ConfigError(f"{where}: {a.split('=')[0]} is set by the grid (one run "
                              "per seed in its own run dir)")


def load_grid(path: str | Path) -> Grid:
    """Reads and checks an arms file.

    Raises:
      ConfigError: one line naming the file and the field at fault.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such arms file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a mapping with name, seeds and arms")
    unknown = sorted(set(data) - GRID_KEYS)
    if unknown:
        raise ConfigError(f"{path}: unknown key {unknown[0]!r} (known: "
                          f"{', '.join(sorted(GRID_KEYS))})")
    name = data.get("name")
    if not isinstance(name, str) or not NAME.match(name):
        raise ConfigError(f"{path}: name: required, letters, digits, _ . - "
                          f"(got {name!r})")
    seeds = data.get("seeds", 3)
    if isinstance(seeds, bool):
        seeds = None
    if isinstance(seeds, int):
        if seeds < 1:
            raise ConfigError(f"{path}: seeds: must be >= 1, got {seeds}")
        seeds = list(range(seeds))
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
            or len(set(seeds)) != len(seeds)):
        raise ConfigError(f"{path}: seeds: a count or a list of distinct integers, got "
                          f"{data.get('seeds')!r}")
    where = f"{path}: train"
    common = _args(data.get("train"), where)
    _check_reserved(common, where)
    common_evals = _evaluations(data.get("evaluations"), f"{path}: evaluations")
    raw_arms = data.get("arms")
    if not isinstance(raw_arms, list) or not raw_arms:
        raise ConfigError(f"{path}: arms: a non-empty list of arms")
    arms, names = [], set()
    for i, a in enumerate(raw_arms):
        if not isinstance(a, dict):
            raise ConfigError(f"{path}: arms[{i}]: must be a mapping with name and "
                              "train")
        aname = a.get("name")
        if not isinstance(aname, str) or not NAME.match(aname):
            raise ConfigError(f"{path}: arms[{i}].name: required, letters, digits, "
                              f"_ . - (got {aname!r})")
        unknown = sorted(set(a) - ARM_KEYS)
        if unknown:
            raise ConfigError(f"{path}: arm {aname}: unknown key {unknown[0]!r} "
                              f"(known: {', '.join(sorted(ARM_KEYS))})")
        if aname in names:
            raise ConfigError(f"{path}: arm {aname}: named twice")
        names.add(aname)
        where = f"{path}: arm {aname}: train"
        own = _args(a.get("train"), where)
        _check_reserved(own, where)
        evals = {**common_evals, **_evaluations(a.get("evaluations"),
                                                f"{path}: arm {aname}: evaluations")}
        arms.append(Arm(aname, str(a.get("label", aname)), common + own, evals))
    rows = {r for arm in arms for r in row_names(arm)}

    def check_row(value: Any, where: str) -> str:
        if value not in rows:
            raise ConfigError(f"{path}: {where}: {value!r} is no arm (or "
                              f"arm/evaluation) of the grid (rows: "
                              f"{', '.join(sorted(rows))})")
        return value

    ref = data.get("reference")
    if ref is not None:
        check_row(ref, "reference")
    pairs = data.get("comparisons") or []
    if not isinstance(pairs, list) or not all(
            isinstance(p, list) and len(p) == 2 for p in pairs):
        raise ConfigError(f"{path}: comparisons: a list of pairs [row, reference]")
    pairs = tuple((check_row(a, f"comparisons[{i}]"), check_row(b, f"comparisons[{i}]"))
                  for i, (a, b) in enumerate(pairs))
    for a, b in pairs:
        if a == b:
            raise ConfigError(f"{path}: comparisons: {a!r} against itself")
    return Grid(name, str(data.get("title", name)), str(data.get("description", "")),
                tuple(seeds), ref, tuple(arms), str(path), pairs)


def row_names(arm: Arm) -> list[str]:
    """The rows an arm gives: its own final evaluation, then ``arm/evaluation``."""
    return [arm.name] + [f"{arm.name}/{e}" for e in arm.evaluations]


def _parser_error(err: io.StringIO) -> str:
    """The last line a :class:`uavjax.cli.common.Parser` printed, less its frame."""
    lines = err.getvalue().strip().splitlines()
    msg = lines[-1] if lines else "bad flags"
    return msg.removeprefix("error: ").removesuffix(" (see --help)")


def check_flags(grid: Grid) -> None:
    """Parses every arm's train flags as ``python -m uavjax.train`` would and builds its
    config (cheap: no env is built), and its evaluate flags, so that a bad flag is one
    error before any run starts.

    Raises:
      ConfigError: ``arms file: arm NAME: <the command's error>``.
    """
    from uavjax.cli import evaluate as evaluate_cli
    from uavjax.cli import train as train_cli

    for arm in grid.arms:
        where = f"{grid.path}: arm {arm.name}"
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err):
                args = train_cli.build_parser().parse_intermixed_args(list(arm.train))
            train_cli.config_from_args(args)
        except SystemExit:
            raise ConfigError(f"{where}: train: {_parser_error(err)}") from None
        except ConfigError as e:
            raise ConfigError(f"{where}: train: {e}") from None
        for ename, flags in arm.evaluations.items():
            err = io.StringIO()
            try:
                with contextlib.redirect_stderr(err):
                    evaluate_cli.build_parser().parse_args(["RUN", *flags])
            except SystemExit:
                raise ConfigError(f"{where}: evaluations.{ename}: "
                                  f"{_parser_error(err)}") from None


# --------------------------------------------------------------------------- running


def jobs_of(grid: Grid, runs: Path, arms: Sequence[str] | None = None,
            seeds: Sequence[int] | None = None) -> list[Job]:
    """Every (arm, seed) run, seed-major so that the first seeds of all arms finish
    first (a grid cut short still compares every arm)."""
    chosen = [a for a in grid.arms if arms is None or a.name in arms]
    return [Job(a, s, runs / a.name / f"s{s}") for s in (seeds or grid.seeds)
            for a in chosen]


def train_done(run_dir: Path) -> bool:
    return (run_dir / EVAL_FILE).is_file()


def evaluation_dir(run_dir: Path, name: str) -> Path:
    return run_dir / f"eval-{name}"


def evaluation_done(run_dir: Path, name: str) -> bool:
    return (evaluation_dir(run_dir, name) / EVALUATION_FILE).is_file()


def job_done(job: Job) -> bool:
    return train_done(job.run_dir) and all(
        evaluation_done(job.run_dir, e) for e in job.arm.evaluations)


def train_command(job: Job, python: str = sys.executable) -> list[str]:
    """The ``python -m uavjax.train`` command of a run: new, or ``--resume`` where a
    killed run left its ``config.yaml``."""
    if (job.run_dir / CONFIG_FILE).is_file():
        return [python, "-m", "uavjax.train", "--resume", "--run-dir", str(job.run_dir),
                "--no-progress"]
    return [python, "-m", "uavjax.train", *job.arm.train, "--seed", str(job.seed),
            "--run-dir", str(job.run_dir), "--no-progress"]


def evaluate_command(job: Job, name: str, python: str = sys.executable) -> list[str]:
    return [python, "-m", "uavjax.evaluate", str(job.run_dir), "--out",
            str(evaluation_dir(job.run_dir, name)), *job.arm.evaluations[name]]


class Runner:
    """Runs jobs side by side as subprocesses; stops them at a deadline (SIGINT, so a
    training saves nothing half-written and resumes next time)."""

    def __init__(self, deadline: float | None = None, python: str = sys.executable):
        self.deadline, self.python = deadline, python
        self.lock = threading.Lock()
        self.procs: set[subprocess.Popen] = set()
        self.stopping = False

    def _call(self, cmd: list[str], log: Path) -> int:
        with self.lock:
            if self.stopping or (self.deadline is not None
                                 and time.monotonic() >= self.deadline):
                return -1
            log.parent.mkdir(parents=True, exist_ok=True)
            fh = log.open("a")
            fh.write(f"$ {shlex.join(cmd)}\n")
            fh.flush()
            proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT,
                                    start_new_session=True)
            self.procs.add(proc)
        try:
            while True:
                try:
                    return proc.wait(timeout=1.0)
                except subprocess.TimeoutExpired:
                    if self.deadline is not None and time.monotonic() >= self.deadline:
                        self.stop()
        finally:
            with self.lock:
                self.procs.discard(proc)
            fh.close()

    def stop(self) -> None:
        """Interrupts every running command (each its own process group); kills one
        that has not ended 60 s later."""
        with self.lock:
            self.stopping = True
            procs = list(self.procs)
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)

    def run(self, job: Job) -> dict[str, Any]:
        """Trains (or resumes) and evaluates one job: ``{"status", "rc", "log"}``."""
        log = job.run_dir.parent / f"s{job.seed}.log"
        if not train_done(job.run_dir):
            if job.run_dir.exists() and not (job.run_dir / CONFIG_FILE).is_file():
                shutil.rmtree(job.run_dir)  # started, but nothing to resume from
            rc = self._call(train_command(job, self.python), log)
            if rc != 0 or not train_done(job.run_dir):
                return {"status": "stopped" if rc in (-1, 130) or self.stopping
                        else "failed", "rc": rc, "log": str(log)}
        for name in job.arm.evaluations:
            if not evaluation_done(job.run_dir, name):
                rc = self._call(evaluate_command(job, name, self.python), log)
                if rc != 0:
                    return {"status": "stopped" if rc == -1 or self.stopping
                            else "failed", "rc": rc, "log": str(log),
                            "evaluation": name}
        return {"status": "done", "rc": 0, "log": str(log)}


def _children_hear_sigint() -> None:
    """A shell starts a background job with SIGINT ignored, and a child inherits that
    across exec, so a training would never see the time limit's SIGINT (and be killed
    60 s later, its checkpoint not saved cleanly). Python's own handler here means every
    child starts with the default disposition and turns SIGINT into KeyboardInterrupt."""
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.SIG_IGN):
        signal.signal(signal.SIGINT, signal.default_int_handler)


def run_jobs(todo: Sequence[Job], jobs: int = 1, time_limit: float | None = None,
             python: str = sys.executable) -> dict[str, dict[str, Any]]:
    """Runs ``todo`` ``jobs`` at a time (interrupted after ``time_limit`` s);
    ``{"arm sSEED": {"status": done | failed | stopped, "rc", "log", "wall_s"}}``."""
    statuses: dict[str, dict[str, Any]] = {}
    if not todo:
        return statuses
    deadline = None if time_limit is None else time.monotonic() + time_limit
    _children_hear_sigint()
    runner = Runner(deadline, python)
    start = time.monotonic()

    def one(job: Job) -> None:
        r = runner.run(job)
        r["wall_s"] = round(time.monotonic() - start, 1)
        statuses[f"{job.arm.name} s{job.seed}"] = r
        print(f"{job.arm.name} s{job.seed}: {r['status']} (rc {r['rc']}, "
              f"{r['wall_s']:.0f} s since start; log {r['log']})", flush=True)

    pool = ThreadPoolExecutor(jobs)
    try:
        list(pool.map(one, todo))
    except KeyboardInterrupt:  # stop the runs (they resume next time); summarise
        runner.stop()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return statuses


# --------------------------------------------------------------------------- summary


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _num_uavs(run_dir: Path) -> int:
    """``env.num_uavs`` of the run's ``config.yaml`` (1 without one)."""
    try:
        data = yaml.safe_load((run_dir / CONFIG_FILE).read_text()) or {}
        return int(data.get("env", {}).get("num_uavs", 1))
    except (OSError, yaml.YAMLError, TypeError, ValueError, AttributeError):
        return 1


def _trial_lines(path: Path) -> list[dict[str, Any]]:
    out = []
    if not path.is_file():
        return out
    for line in path.read_text().splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            if line.strip():
                out.append(json.loads(line))
    return out


def per_uav(trials: Sequence[Mapping[str, Any]], num_uavs: int
            ) -> dict[str, Any] | None:
    """Several UAVs per world: the SR of each UAV slot and the share of worlds where
    every UAV arrived, from the per-trial records (world major: trial i is UAV
    ``i mod M`` of world ``i div M``); None for one UAV or no records."""
    if num_uavs < 2 or not trials:
        return None
    ok = [t["outcome"] == "success" for t in sorted(trials, key=lambda t: t["trial"])]
    worlds = len(ok) // num_uavs
    if worlds < 1:
        return None
    ok = ok[:worlds * num_uavs]
    slot = [sum(ok[w * num_uavs + u] for w in range(worlds)) / worlds
            for u in range(num_uavs)]
    every = sum(all(ok[w * num_uavs:(w + 1) * num_uavs])
                for w in range(worlds)) / worlds
    return {"num_uavs": num_uavs, "worlds": worlds, "sr_per_uav": slot,
            "all_arrived_rate": every}


#: The numbers of an evaluation kept per run in the summary.
RUN_KEYS = ("trials", "successes", "sr", "sr_low", "sr_high", "weighted_ass",
            "mean_steps_success", "mean_steps", "mean_distance", "collision_rate",
            "out_of_range_rate", "timeout_rate", "uav_collision_rate", "mean_return",
            "episodes", "env_steps", "train_wall_s")


def run_result(metrics: Mapping[str, Any], trials: Sequence[Mapping[str, Any]],
               num_uavs: int) -> dict[str, Any]:
    """One evaluation's numbers: :func:`uavjax.evaluation.seed_summary` of its metrics
    (successes from SR × trials, the SR's 95 % Wilson interval) plus the UAV–UAV
    collision rate and :func:`per_uav` where there are several UAVs."""
    out = {k: metrics[k] for k in RUN_KEYS if k in metrics}
    out.update(evaluation.seed_summary(metrics))
    out["sr_interval"] = "95 % Wilson over the trials"
    multi = per_uav(trials, num_uavs)
    if multi is not None:
        out.update(multi)
    return out


def collect_results(grid: Grid, runs: Path) -> dict[str, dict[str, dict[str, Any]]]:
    """``{row: {seed: run_result}}`` of every finished evaluation under ``runs``."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for arm in grid.arms:
        for name in row_names(arm):
            out[name] = {}
        for seed in grid.seeds:
            run_dir = runs / arm.name / f"s{seed}"
            m = _num_uavs(run_dir)
            metrics = _read_json(run_dir / EVAL_FILE)
            if metrics is not None:
                out[arm.name][str(seed)] = run_result(
                    metrics, _trial_lines(run_dir / EVAL_TRIALS_FILE), m)
            for ename in arm.evaluations:
                d = evaluation_dir(run_dir, ename)
                metrics = _read_json(d / EVALUATION_FILE)
                if metrics is not None:
                    out[f"{arm.name}/{ename}"][str(seed)] = run_result(
                        metrics, _trial_lines(d / EVALUATION_TRIALS), m)
    return out


def _interval_dict(s: stats.MeanSummary) -> dict[str, Any]:
    return {"n": s.n, "mean": s.mean, "t95_low": s.interval.low,
            "t95_high": s.interval.high, "sample_sd": s.sd}


def _comparison_dict(c: stats.Comparison, seeds: Sequence[str]) -> dict[str, Any]:
    d = c.difference
    return {"difference": d.estimate, "low": d.low, "high": d.high,
            "confidence": d.confidence, "method": d.method, "paired": c.paired,
            "seeds": list(seeds), "verdict": c.verdict, "claim": c.claim}


def compare_paired(per_seed: Mapping[str, Mapping[str, Any]],
                   ref: Mapping[str, Mapping[str, Any]], metric: str = "sr",
                   higher_is_better: bool = True) -> dict[str, Any] | None:
    """``row − reference`` on ``metric`` over the seeds both define it, paired by seed
    (:func:`uavjax.stats.compare`); None with no shared seed."""
    seeds = sorted((s for s in per_seed if s in ref and per_seed[s].get(metric)
                    is not None and ref[s].get(metric) is not None), key=int)
    if not seeds:
        return None
    c = stats.compare([per_seed[s][metric] for s in seeds],
                      [ref[s][metric] for s in seeds], paired=True,
                      higher_is_better=higher_is_better)
    return _comparison_dict(c, seeds)


def summarize_grid(grid: Grid, results: Mapping[str, Mapping[str, Mapping[str, Any]]]
                   ) -> dict[str, Any]:
    """Per row: the runs, :func:`uavjax.evaluation.model_row` across seeds, SR's mean
    with its 95 % t interval and sample sd (named so), the UAV–UAV collision rate's and
    the per-slot SRs' means where present, and the comparison with the reference on SR
    (and on the UAV–UAV collision rate), paired by seed."""
    rows: dict[str, Any] = {}
    ref = results.get(grid.reference) if grid.reference else None
    for arm in grid.arms:
        for name in row_names(arm):
            per_seed = results.get(name, {})
            entry: dict[str, Any] = {
                "arm": arm.name, "label": arm.label,
                "evaluation": name.split("/", 1)[1] if "/" in name else None,
                "seeds": sorted(per_seed, key=int), "runs": dict(per_seed)}
            if per_seed:
                entry["row"] = evaluation.model_row(
                    {s: per_seed[s] for s in entry["seeds"]})
                entry["sr_across_seeds"] = _interval_dict(stats.mean_interval(
                    [per_seed[s]["sr"] for s in entry["seeds"]]))
                uav = [per_seed[s]["uav_collision_rate"] for s in entry["seeds"]
                       if per_seed[s].get("uav_collision_rate") is not None]
                if uav:
                    entry["uav_collision_rate_across_seeds"] = _interval_dict(
                        stats.mean_interval(uav))
                every = [per_seed[s]["all_arrived_rate"] for s in entry["seeds"]
                         if "all_arrived_rate" in per_seed[s]]
                if every:
                    entry["all_arrived_rate_across_seeds"] = _interval_dict(
                        stats.mean_interval(every))
                slots = [per_seed[s]["sr_per_uav"] for s in entry["seeds"]
                         if "sr_per_uav" in per_seed[s]]
                if slots:
                    entry["sr_per_uav_mean"] = [sum(v) / len(v)
                                                for v in zip(*slots, strict=True)]
                if ref is not None and name != grid.reference:
                    vs = {"sr": compare_paired(per_seed, ref, "sr")}
                    if uav:
                        vs["uav_collision_rate"] = compare_paired(
                            per_seed, ref, "uav_collision_rate", higher_is_better=False)
                    entry["vs_reference"] = vs
            rows[name] = entry
    return rows


def comparisons(grid: Grid, results: Mapping[str, Mapping[str, Mapping[str, Any]]]
                ) -> list[dict[str, Any]]:
    """Each pair of :meth:`Grid.pairs` with results in both rows: ``row − reference``
    on SR (and on the UAV–UAV collision rate where both have one), paired by seed."""
    out = []
    for row, ref in grid.pairs():
        a, b = results.get(row, {}), results.get(ref, {})
        sr = compare_paired(a, b, "sr")
        if sr is None:
            continue
        entry = {"row": row, "reference": ref, "sr": sr}
        uav = compare_paired(a, b, "uav_collision_rate", higher_is_better=False)
        if uav is not None:
            entry["uav_collision_rate"] = uav
        out.append(entry)
    return out


def summary(grid: Grid, runs: Path, statuses: Mapping[str, Any] | None = None
            ) -> dict[str, Any]:
    """The summary JSON of the grid's runs under ``runs`` (provenance added when
    written by :func:`uavjax.benchmarks._common.write_json`)."""
    results = collect_results(grid, runs)
    rows = summarize_grid(grid, results)
    missing = [f"{name} s{s}" for name, r in rows.items() for s in grid.seeds
               if str(s) not in r["runs"]]
    return {
        "grid": grid.name, "title": grid.title, "description": grid.description,
        "arms_file": grid.path, "runs_dir": str(runs), "seeds": list(grid.seeds),
        "reference": grid.reference,
        "comparisons": comparisons(grid, results),
        "arms": {a.name: {"label": a.label, "train": list(a.train),
                          "evaluations": {k: list(v) for k, v in a.evaluations.items()}}
                 for a in grid.arms},
        "intervals": {"run_sr": "95 % Wilson over the run's evaluation trials",
                      "across_seeds": "mean, 95 % t interval (n - 1 df), sample sd "
                      "(n - 1)", "comparisons": "row - reference, paired by seed: 95 % "
                      f"t interval of the differences; 'better' / 'worse' only when it "
                      f"excludes 0; a claim only with >= {stats.MIN_SEEDS} seeds"},
        "rows": rows, "missing": missing, "statuses": dict(statuses or {}),
    }


# --------------------------------------------------------------------------- markdown


def _uav_cell(entry: Mapping[str, Any]) -> str:
    s = entry.get("uav_collision_rate_across_seeds")
    if s is None:
        return MISSING
    if s["n"] < 2:
        return num(s["mean"])
    return f"{s['mean']:.2f} {ci(s['t95_low'], s['t95_high'])}"


def _per_seed_cell(entry: Mapping[str, Any]) -> str:
    per = entry["row"]["per_seed"]
    return " · ".join(f"{per[s]['sr']:.2f} {ci(per[s]['sr_low'], per[s]['sr_high'])}"
                      for s in entry["row"]["seeds"])


def markdown(data: Mapping[str, Any]) -> str:
    """The grid's table (one line per row with results) and each row against the
    reference (paired by seed), from a summary JSON; what is missing is said."""
    rows = {k: v for k, v in data["rows"].items() if "row" in v}
    if not rows:
        return f"**{data['title']}**: no run finished yet."
    multi = any("uav_collision_rate_across_seeds" in v for v in rows.values())
    sr = "per-UAV SR ↑" if multi else "SR ↑"
    header = ["Arm", "seeds", f"{sr}: mean [95 % t], sample sd",
              f"{sr.removesuffix(' ↑')} per seed [95 % Wilson]", "Weighted-ASS ↓ [95 % t]",
              "mean steps", "collision"]
    if multi:
        header += ["UAV–UAV collision [95 % t]", "all UAVs arrived"]
    def label(name: str) -> str:
        v = data["rows"][name]
        return v["label"] + (f" / {v['evaluation']}" if v["evaluation"] else "")

    body = []
    for name, v in rows.items():
        row = v["row"]
        cells = [label(name), len(row["seeds"]), sr_cell(row), _per_seed_cell(v),
                 metric_cell(row, "weighted_ass"), metric_cell(row, "mean_steps"),
                 num(row["collision_rate"]["mean"]) if "collision_rate" in row
                 else MISSING]
        if multi:
            every = v.get("all_arrived_rate_across_seeds")
            cells += [_uav_cell(v), MISSING if every is None else num(every["mean"])]
        body.append(cells)
    trials = sorted({r["trials"] for v in rows.values() for r in v["runs"].values()})
    parts = [f"**{data['title']}** ({', '.join(map(str, trials))} evaluation "
             "trials per run; SR per run with its 95 % Wilson interval; across seeds "
             "the mean, its 95 % t interval and the sample sd)",
             table(header, body, "lrllrrr" + ("rr" if multi else ""))]
    lines = []
    for c in data.get("comparisons", []):
        vs = c["sr"]
        n = len(vs["seeds"])
        comp = stats.Comparison(stats.Interval(vs["difference"], vs["low"], vs["high"],
                                               vs["confidence"], vs["method"]),
                                vs["verdict"], True, n, n, stats.MIN_SEEDS)
        lines.append(comparison_line(label(c["row"]), label(c["reference"]), comp))
    if lines:
        parts.append("\n".join(lines))
    if data.get("missing"):
        todo: dict[str, list[str]] = {}
        for item in data["missing"]:
            row, seed = item.rsplit(" s", 1)
            todo.setdefault(row, []).append(seed)
        parts.append("Not finished (row: seeds): " + "; ".join(
            f"{row} {', '.join(seeds)}" for row, seeds in todo.items()) + ".")
    return "\n\n".join(parts)


# --------------------------------------------------------------------------- command


def default_summary_path(grid: Grid) -> Path:
    """``benchmarks/results/grid_<name>_<device>.json``."""
    return RESULTS_DIR / f"grid_{grid.name}_{device_slug()}.json"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("arms_file", type=Path, help="the grid's YAML (benchmarks/grids/)")
    p.add_argument("--runs", type=Path, help="runs root (default runs/grids/<name>)")
    p.add_argument("--summary", type=Path, help="summary JSON (default "
                   "benchmarks/results/grid_<name>_<device>.json)")
    p.add_argument("--jobs", type=int, default=1, help="runs side by side (1)")
    p.add_argument("--arms", help="only these arms (comma separated)")
    p.add_argument("--seeds", help="only these seeds (comma separated)")
    p.add_argument("--time-limit", type=float, metavar="S",
                   help="stop (interrupt) the runs after S seconds; a rerun resumes")
    p.add_argument("--dry-run", action="store_true",
                   help="check the arms file and every arm's flags; print the commands")
    p.add_argument("--summary-only", action="store_true",
                   help="run nothing: summarise the finished runs")
    p.add_argument("--extra-train", default="", metavar="FLAGS",
                   help="flags added to every training, e.g. a smoke check at a tiny "
                   "size: \"--num-envs 4 train.max_env_steps=400 train.eval_trials=4\" "
                   "(use another --runs and --summary)")
    p.add_argument("--extra-evaluate", default="", metavar="FLAGS",
                   help="flags added to every extra evaluation, e.g. \"--trials 4\"")
    p.add_argument("--no-check", action="store_true",
                   help="skip parsing every arm's flags before starting")
    return p


def with_extra(grid: Grid, train: Sequence[str], evaluate: Sequence[str]) -> Grid:
    """The grid with ``train`` flags after every arm's and ``evaluate`` flags after
    every extra evaluation's."""
    _check_reserved(train, "--extra-train")
    return grid._replace(arms=tuple(a._replace(
        train=a.train + tuple(train),
        evaluations={k: v + tuple(evaluate) for k, v in a.evaluations.items()})
        for a in grid.arms))


def _select(grid: Grid, arms: str | None, seeds: str | None
            ) -> tuple[list[str] | None, list[int] | None]:
    names = None if arms is None else [a.strip() for a in arms.split(",") if a.strip()]
    known = {a.name for a in grid.arms}
    for n in names or ():
        if n not in known:
            raise ConfigError(f"--arms: {n!r} is no arm of {grid.path} (arms: "
                              f"{', '.join(a.name for a in grid.arms)})")
    chosen = None
    if seeds is not None:
        try:
            chosen = [int(s) for s in seeds.split(",") if s.strip()]
        except ValueError:
            raise ConfigError(f"--seeds: integers separated by commas, got {seeds!r}"
                              ) from None
        bad = [s for s in chosen if s not in grid.seeds]
        if bad:
            raise ConfigError(f"--seeds: {bad[0]} is not a seed of the grid "
                              f"({list(grid.seeds)})")
    return names, chosen


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.jobs < 1:
            raise ConfigError(f"--jobs: must be >= 1, got {args.jobs}")
        grid = with_extra(load_grid(args.arms_file),
                          _args(args.extra_train, "--extra-train"),
                          _args(args.extra_evaluate, "--extra-evaluate"))
        arms, seeds = _select(grid, args.arms, args.seeds)
        if not (args.no_check or args.summary_only):
            check_flags(grid)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    runs = args.runs or Path("runs") / "grids" / grid.name
    out = args.summary or default_summary_path(grid)
    jobs = jobs_of(grid, runs, arms, seeds)
    todo = [j for j in jobs if not job_done(j)]
    print(f"# grid {grid.name}: {len(grid.arms)} arms × {len(grid.seeds)} seeds; "
          f"{len(jobs) - len(todo)} of {len(jobs)} runs done; runs in {runs}")
    if args.dry_run:
        for j in todo:
            print(shlex.join(train_command(j)))
            for e in j.arm.evaluations:
                print(shlex.join(evaluate_command(j, e)))
        return 0
    statuses = {} if args.summary_only else run_jobs(todo, args.jobs, args.time_limit)
    data = summary(grid, runs, statuses)
    write_json(out, data)
    print(markdown(data))
    print(f"wrote {out}")
    failed = [k for k, v in statuses.items() if v["status"] == "failed"]
    if failed:
        print(f"failed: {', '.join(failed)} (see their logs)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
