"""``python -m uavjax.reproduce``: the paper's whole study in one command (SPEC §10).

For each scene (``--scene urban|rural|forest|all``) and seed (``--seeds N``) it runs the
paper's timeline (fig. 5) for the five models of its tables 1–3 — DDPG (distance
sensor), DDPG (depth), TD3 (depth), DDPG-H (depth), TD3-H (depth):

1. the scene picture (fig. 6) and the frozen depth encoder (cached, or pre-trained once);
2. train the three baselines (``python -m uavjax.train``) and evaluate each;
3. collect groups of 5 steps by flying the *depth* baselines (``uavjax.collect``): half
   the groups from DDPG (depth), half from TD3 (depth), merged into one dataset. The
   paper (§3.3, fig. 5) trains "the initial DDPG and TD3", then trains one avoidance
   recogniser on "the collected temporary dataset" of 2000 groups, whose features must
   be those of the -H models (depth: 49 values); ``--collect-from ddpg|td3`` flies one;
4. label them: the expert rule (``uavjax.label --expert``) unless ``--labels FILE`` gives
   a person's label file for that dataset (matched by the dataset id in its header);
5. train the classifier (``uavjax.classifier``), then DDPG-H and TD3-H with
   ``--avoidance classifier:PATH``, and evaluate them.

Every model is evaluated over ``--trials`` (100) fixed-seed trials by
:func:`uavjax.evaluate.evaluate_run`. ``--budget F`` scales the training length
(``1500 × F`` episodes, at least 8) and the collection (``2000 × F`` groups, at least 20).

Each stage works in its own directory ``OUT/stages/<scene>/[s<seed>/]<stage>/`` (a
``log.txt`` of everything it printed) and ends by writing ``DONE.json`` (its result, its
settings' fingerprint, the ids of the stage runs it used). A rerun skips the stages that
are done with the same settings and inputs, redoes those whose settings or inputs
changed (e.g. a new ``--labels`` file redoes labels, classifier and the -H models; a new
``--trials`` only the evaluations), and continues an interrupted training from its last
checkpoint (``train --resume``). One progress line follows the whole study.
``--jobs N`` runs up to N stages at once whose inputs are done (the baselines, the
scenes and the seeds are independent), each in a spawned process writing to its log.

Results, in ``OUT`` (default ``results/``), rewritten after every scene and at the end:

* ``table_<scene>.md`` / ``.csv``: the paper's table (SR ↑, weighted ASS ↓; mean ± sample
  standard deviation over seeds) with the paper's own numbers beside ours, failure
  rates, and whether the aims hold (each -H model beats its plain counterpart; our TD3-H
  beats the paper's best SR); ``tables.md`` holds all scenes;
* ``ma_reward_<scene>.png`` (fig. 7): the five ma-reward curves (seeds: mean, shaded
  range); ``trajectories_<scene>.png`` (fig. 8): each model's evaluation flights (seed 0);
  ``scene_<scene>.png`` (fig. 6): the scene trained in;
* ``config.yaml`` (the study's settings and every run's full config), ``versions.json``
  (Python, jax, mujoco, …, the uavjax commit, the device), ``study.json`` (every number).

Overrides after the flags go to training (``train.``, ``agent.``, ``env.``,
``encoder.``), or to the study's own steps: ``collect.<field>`` (e.g.
``collect.num_envs=16``), ``classifier.<field>`` (e.g. ``classifier.steps=500``),
``label.rule|lookahead|climb`` (the expert rule). Exit codes: 0 done, 1 a stage failed
(its log is named), 2 bad input (one line), 130 interrupted (rerun to resume).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uavjax import config as config_lib
from uavjax.config import ConfigError
from uavjax.files import write_atomic

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

SCENES = ("urban", "rural", "forest")
PAPER_EPISODES = 1500
PAPER_GROUPS = 2000
MIN_EPISODES = 8
MIN_GROUPS = 20
#: Collection stops after this many env steps per group (unless ``collect.max_env_steps``
#: says otherwise) and takes the windows it has: a weak policy (a small ``--budget``)
#: may never fly near enough obstacles to fill the "near" half.
COLLECT_STEPS_PER_GROUP = 500
#: Smallest random-action warm-up of a scaled-down training (two batches of 256).
MIN_WARMUP = 512
DONE_FILE = "DONE.json"
STAGE_FILE = "stage.json"
LOG_FILE = "log.txt"
#: Training keys the study sets itself (with its flags), so overrides may not.
RESERVED = {
    "train.total_episodes": "--budget",
    "train.seed": "--seeds",
    "train.eval_trials": "--trials",
    "env.obs": "the model list",
    "env.avoidance.source": "the model list",
}
TRAIN_SECTIONS = ("train", "agent", "env", "encoder", "td3", "ddpg")
OWN_SECTIONS = ("collect", "classifier", "label")
LABEL_KEYS = ("rule", "lookahead", "climb")
#: Order of the steps of a seed's timeline, for ``--stop-after``.
PHASES = ("baselines", "collect", "label", "classifier", "hitl")


@dataclasses.dataclass(frozen=True)
class Model:
    """One row of the paper's tables."""

    key: str
    algo: str
    obs: str
    hitl: bool

    @property
    def label(self) -> str:
        from uavjax.evaluate import model_label

        return model_label(self.algo, self.obs, "classifier" if self.hitl else "none")


MODELS = (
    Model("ddpg_sensors", "ddpg", "sensors", False),
    Model("ddpg_depth", "ddpg", "depth", False),
    Model("td3_depth", "td3", "depth", False),
    Model("ddpg_h_depth", "ddpg", "depth", True),
    Model("td3_h_depth", "td3", "depth", True),
)
MODEL_BY_KEY = {m.key: m for m in MODELS}
#: Each -H model and the plain model it should beat.
PLAIN_OF = {"ddpg_h_depth": "ddpg_depth", "td3_h_depth": "td3_depth"}
#: The paper's tables 1 (urban), 2 (rural) and 3 (forest): (SR, weighted ASS).
PAPER = {
    "urban": {
        "ddpg_sensors": (0.59, 412.59),
        "ddpg_depth": (0.73, 264.36),
        "td3_depth": (0.85, 287.52),
        "ddpg_h_depth": (0.92, 179.77),
        "td3_h_depth": (0.94, 238.44),
    },
    "rural": {
        "ddpg_sensors": (0.39, 317.33),
        "ddpg_depth": (0.57, 201.90),
        "td3_depth": (0.51, 239.31),
        "ddpg_h_depth": (0.65, 177.38),
        "td3_h_depth": (0.62, 218.32),
    },
    "forest": {
        "ddpg_sensors": (0.57, 317.33),
        "ddpg_depth": (0.75, 205.43),
        "td3_depth": (0.80, 236.44),
        "ddpg_h_depth": (0.81, 224.58),
        "td3_h_depth": (0.85, 185.25),
    },
}
PAPER_TABLE = {"urban": 1, "rural": 2, "forest": 3}


class StageError(RuntimeError):
    """A stage failed; the message is one line."""


# --------------------------------------------------------------------------- settings


@dataclasses.dataclass(frozen=True)
class Settings:
    """What a study is made of (the flags of ``python -m uavjax.reproduce``)."""

    scenes: tuple[str, ...]
    seeds: int = 1
    budget: float = 1.0
    trials: int = 100
    out: Path = Path("results")
    labels: tuple[Path, ...] = ()
    config: Path | None = None
    train_overrides: tuple[str, ...] = ()
    collect: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    classifier: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    label: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    collect_from: str = "both"
    stop_after: str | None = None
    num_envs: int | None = None

    @property
    def episodes(self) -> int:
        """Training episodes of every model: 1500 × budget, at least 8."""
        return max(MIN_EPISODES, round(PAPER_EPISODES * self.budget))

    @property
    def warmup_steps(self) -> int | None:
        """Random-action warm-up of every training: the trainer's default (5000
        transitions) × budget, at least 512, below the paper's budget; None (the
        default) at it. Unscaled, a quick look would be mostly random flight (75
        episodes of 64 envs are ≈ 6400–13 000 transitions). A ``train.warmup_steps``
        override wins."""
        if self.budget >= 1:
            return None
        from uavjax.training import TrainConfig  # noqa: PLC0415

        return max(MIN_WARMUP, round(TrainConfig().warmup_steps * self.budget))

    @property
    def groups(self) -> int:
        """Groups collected per (scene, seed): 2000 × budget, at least 20."""
        if "groups" in self.collect:
            return int(self.collect["groups"])
        return max(MIN_GROUPS, round(PAPER_GROUPS * self.budget))

    @property
    def sources(self) -> tuple[str, ...]:
        """The baselines the groups are collected from."""
        return {"both": ("ddpg_depth", "td3_depth"), "ddpg": ("ddpg_depth",),
                "td3": ("td3_depth",)}[self.collect_from]

    def as_dict(self) -> dict[str, Any]:
        return {
            "scenes": list(self.scenes), "seeds": self.seeds, "budget": self.budget,
            "episodes": self.episodes, "groups": self.groups, "trials": self.trials,
            "out": str(self.out), "labels": [str(p) for p in self.labels],
            "config": None if self.config is None else str(self.config),
            "overrides": list(self.train_overrides), "collect": dict(self.collect),
            "classifier": dict(self.classifier), "label": dict(self.label),
            "collect_from": self.collect_from, "stop_after": self.stop_after,
            "num_envs": self.num_envs,
        }


def split_overrides(texts: Sequence[str]) -> tuple[list[str], dict[str, dict]]:
    """Training overrides, and ``{section: {key: value}}`` of the study's own steps.

    Raises:
      ConfigError: a key of no known section, or one the study sets itself.
    """
    train: list[str] = []
    own: dict[str, dict] = {s: {} for s in OWN_SECTIONS}
    for text in texts:
        keys, value = config_lib.parse_override(text)
        dotted = ".".join(keys)
        if keys[0] in TRAIN_SECTIONS:
            norm = "agent." + dotted.split(".", 1)[1] if keys[0] in ("td3", "ddpg") else (
                dotted)
            if norm in RESERVED:
                raise ConfigError(f"override {text!r}: {norm} is set by the study; use "
                                  f"{RESERVED[norm]}")
            train.append(text)
        elif keys[0] in OWN_SECTIONS:
            if len(keys) != 2:
                raise ConfigError(f"override {text!r}: expected {keys[0]}.FIELD=VALUE")
            if keys[0] == "label" and keys[1] not in LABEL_KEYS:
                raise ConfigError(f"override {text!r}: label.{keys[1]}: unknown key "
                                  f"(known: {', '.join(LABEL_KEYS)})")
            own[keys[0]][keys[1]] = value
        else:
            raise ConfigError(f"override {text!r}: the key must start with one of "
                              f"{', '.join(s + '.' for s in TRAIN_SECTIONS + OWN_SECTIONS)}")
    return train, own


def _collect_config(settings: Settings, groups: int, seed: int):
    from uavjax.collect import CollectConfig

    data = {"max_env_steps": max(10_000, COLLECT_STEPS_PER_GROUP * groups),
            **settings.collect, "groups": groups, "seed": seed}
    return config_lib.from_dict(CollectConfig, data, prefix="collect.")


def _classifier_config(settings: Settings, seed: int):
    from uavjax.classifier import ClassifierConfig

    data = {"seed": seed, **settings.classifier}
    return config_lib.from_dict(ClassifierConfig, data, prefix="classifier.")


def _expert_rule(settings: Settings):
    from uavjax.label import ExpertRule

    rule = ExpertRule(**settings.label)
    if rule.rule not in ("last", "any"):
        raise ConfigError(f"label.rule: {rule.rule!r} is not one of last, any")
    for k in ("lookahead", "climb"):
        v = getattr(rule, k)
        if v is not None and (not isinstance(v, int | float) or isinstance(v, bool)
                              or v < 0):
            raise ConfigError(f"label.{k}: must be a number >= 0, got {v!r}")
    return rule


def _run_config(settings: Settings, scene: str, model: Model, seed: int = 0):
    """The training config of ``model`` (the -H models without their classifier)."""
    from uavjax.training import run_config

    return run_config(scene=scene, algo=model.algo, obs=model.obs, avoidance="none",
                      config=settings.config, overrides=settings.train_overrides,
                      seed=seed, total_episodes=settings.episodes,
                      eval_trials=settings.trials, num_envs=settings.num_envs)


def validate(settings: Settings) -> None:
    """Checks everything that can be checked before running (one-line ConfigErrors)."""
    from uavjax.label import read_labels

    for scene in settings.scenes:
        for model in MODELS:
            _run_config(settings, scene, model)
    _collect_config(settings, max(1, settings.groups // len(settings.sources)), 0)
    _classifier_config(settings, 0)
    _expert_rule(settings)
    for path in settings.labels:
        read_labels(path)


# --------------------------------------------------------------------------- stages


@dataclasses.dataclass
class Stage:
    """One step of the study: runs in its own directory, ends with ``DONE.json``.

    ``params()`` (evaluated once the dependencies are done) is what the stage is a
    function of besides its dependencies' outputs; ``action(stage, dir)`` does the work
    and returns the result recorded in ``DONE.json``.
    """

    id: str
    title: str
    kind: str
    phase: str
    deps: tuple[str, ...]
    params: Callable[[], dict[str, Any]]
    action: Callable[[Stage, Path], dict[str, Any]]
    scene: str
    seed: int | None = None
    model: str | None = None
    command: Callable[[], str] | None = None  # the equivalent command line, for --dry-run
    resumable: bool = False


def _sha(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _file_sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _write_json(path: Path, data: Any) -> None:
    write_atomic(path, json.dumps(data, indent=2, default=str) + "\n")


class Study:
    """The plan of a study (its stages in order) and where each stage stands."""

    def __init__(self, settings: Settings):
        self.s = settings
        self.out = Path(settings.out)
        self.stages: list[Stage] = []
        self._plan()
        self.by_id = {st.id: st for st in self.stages}
        self._fp: dict[str, str | None] = {}
        self._status: dict[str, tuple[str, str]] = {}

    def forget(self) -> None:
        """Drops the remembered fingerprints and states (after a stage ran)."""
        self._fp.clear()
        self._status.clear()

    # ----------------------------------------------------------------- paths

    def dir(self, stage_id: str) -> Path:
        return self.out / "stages" / stage_id

    def run_dir(self, scene: str, seed: int, key: str) -> Path:
        return self.dir(f"{scene}/s{seed}/train_{key}") / "run"

    def eval_dir(self, scene: str, seed: int, key: str) -> Path:
        return self.dir(f"{scene}/s{seed}/eval_{key}") / "eval"

    def dataset_dir(self, scene: str, seed: int) -> Path:
        return self.dir(f"{scene}/s{seed}/collect") / "dataset"

    def labels_path(self, scene: str, seed: int) -> Path:
        return self.dir(f"{scene}/s{seed}/label") / "labels.jsonl"

    def classifier_dir(self, scene: str, seed: int) -> Path:
        return self.dir(f"{scene}/s{seed}/classifier") / "classifier"

    def encoder_dir(self, scene: str) -> Path:
        return self.dir(f"{scene}/encoder") / "encoder"

    def picture(self, scene: str) -> Path:
        return self.dir(f"{scene}/picture") / "scene.png"

    # ----------------------------------------------------------------- plan

    def _plan(self) -> None:
        s = self.s
        for scene in s.scenes:
            self._add(Stage(
                id=f"{scene}/picture", title=f"scene picture {scene}", kind="picture",
                phase="baselines", deps=(), scene=scene,
                params=lambda scene=scene: self._picture_params(scene),
                action=self._do_picture))
            self._add(Stage(
                id=f"{scene}/encoder", title=f"depth encoder {scene}", kind="encoder",
                phase="baselines", deps=(), scene=scene,
                params=lambda scene=scene: self._encoder_params(scene),
                action=self._do_encoder,
                command=lambda scene=scene: (
                    f"python -m uavjax.pretrain_encoder --scene {scene} (only if none "
                    "is cached)")))
            for seed in range(s.seeds):
                pre = f"{scene}/s{seed}"
                base = [m for m in MODELS if not m.hitl]
                for m in base:
                    self._add_train_eval(scene, seed, m)
                self._add(Stage(
                    id=f"{pre}/collect", title=f"collect {s.groups} groups {scene} "
                    f"s{seed}", kind="collect", phase="collect",
                    deps=tuple(f"{pre}/train_{k}" for k in s.sources), scene=scene,
                    seed=seed, params=lambda scene=scene, seed=seed: self._collect_params(
                        scene, seed),
                    action=self._do_collect,
                    command=lambda scene=scene, seed=seed: self._collect_command(
                        scene, seed)))
                self._add(Stage(
                    id=f"{pre}/label", title=f"label {scene} s{seed}", kind="label",
                    phase="label", deps=(f"{pre}/collect",), scene=scene, seed=seed,
                    params=lambda scene=scene, seed=seed: self._label_params(scene, seed),
                    action=self._do_label,
                    command=lambda scene=scene, seed=seed: self._label_command(
                        scene, seed)))
                self._add(Stage(
                    id=f"{pre}/classifier", title=f"classifier {scene} s{seed}",
                    kind="classifier", phase="classifier",
                    deps=(f"{pre}/collect", f"{pre}/label"), scene=scene, seed=seed,
                    params=lambda seed=seed: {"config": config_lib.to_dict(
                        _classifier_config(self.s, seed))},
                    action=self._do_classifier,
                    command=lambda scene=scene, seed=seed: (
                        "python -m uavjax.classifier train "
                        f"{self.dataset_dir(scene, seed)} {self.labels_path(scene, seed)}"
                        f" --out {self.classifier_dir(scene, seed)} --seed {seed}")))
                for m in MODELS:
                    if m.hitl:
                        self._add_train_eval(scene, seed, m)

    def _add(self, stage: Stage) -> None:
        self.stages.append(stage)

    def _add_train_eval(self, scene: str, seed: int, m: Model) -> None:
        pre = f"{scene}/s{seed}"
        deps = []
        if m.obs == "depth":
            deps.append(f"{scene}/encoder")
        if m.hitl:
            deps.append(f"{pre}/classifier")
        phase = "hitl" if m.hitl else "baselines"
        self._add(Stage(
            id=f"{pre}/train_{m.key}", title=f"train {m.label} {scene} s{seed}",
            kind="train", phase=phase, deps=tuple(deps), scene=scene, seed=seed,
            model=m.key, resumable=True,
            params=lambda scene=scene, seed=seed, m=m: self._train_params(scene, seed, m),
            action=self._do_train,
            command=lambda scene=scene, seed=seed, m=m: "python -m uavjax.train " + (
                shlex.join(self._train_argv(scene, seed, m)))))
        self._add(Stage(
            id=f"{pre}/eval_{m.key}", title=f"evaluate {m.label} {scene} s{seed}",
            kind="evaluate", phase=phase, deps=(f"{pre}/train_{m.key}",), scene=scene,
            seed=seed, model=m.key, params=lambda: {"trials": self.s.trials},
            action=self._do_evaluate,
            command=lambda scene=scene, seed=seed, m=m: (
                f"python -m uavjax.evaluate {self.run_dir(scene, seed, m.key)} "
                f"--trials {self.s.trials} --out {self.eval_dir(scene, seed, m.key)}")))

    def selected(self) -> list[Stage]:
        """The stages ``--stop-after`` lets run (all of them without it)."""
        if self.s.stop_after is None:
            return list(self.stages)
        last = PHASES.index(self.s.stop_after)
        return [st for st in self.stages if PHASES.index(st.phase) <= last]

    # ----------------------------------------------------------------- state

    def record(self, stage_id: str) -> dict[str, Any] | None:
        """``DONE.json`` of a stage, or None."""
        rec = _read_json(self.dir(stage_id) / DONE_FILE)
        return rec if isinstance(rec, dict) and "fingerprint" in rec else None

    def fingerprint(self, st: Stage) -> str:
        if st.id not in self._fp:
            self._fp[st.id] = _sha({"kind": st.kind, "params": st.params()})
        return self._fp[st.id]

    def status(self, st: Stage) -> tuple[str, str]:
        """``(state, why)``: ``done``, ``run`` (never run), ``resume`` (an interrupted
        training with the same settings), ``redo`` (done or begun with other settings or
        inputs), or ``wait`` (a dependency is to run or redo first)."""
        if st.id not in self._status:
            self._status[st.id] = self._status_of(st)
        return self._status[st.id]

    def _status_of(self, st: Stage) -> tuple[str, str]:
        waiting = [d for d in st.deps if self.status(self.by_id[d])[0] != "done"]
        if waiting:
            return "wait", "after " + ", ".join(waiting)
        deps = {d: self.record(d) for d in st.deps}
        fp = self.fingerprint(st)
        inputs = {d: r["run_id"] for d, r in deps.items()}
        rec = self.record(st.id)
        if rec is not None:
            if rec["fingerprint"] != fp:
                return "redo", "its settings changed"
            if rec.get("inputs") != inputs:
                return "redo", "an input was redone"
            return "done", ""
        started = _read_json(self.dir(st.id) / STAGE_FILE)
        if isinstance(started, dict):
            if (st.resumable and started.get("fingerprint") == fp
                    and started.get("inputs") == inputs
                    and (self.dir(st.id) / "run" / "config.yaml").is_file()):
                return "resume", "interrupted"
            return "redo", "an earlier attempt did not finish"
        return "run", ""

    # ----------------------------------------------------------------- params

    def _picture_params(self, scene: str) -> dict[str, Any]:
        cfg = _run_config(self.s, scene, MODEL_BY_KEY["ddpg_sensors"])
        return {"scene": config_lib.to_dict(cfg.env.scene)}

    def _encoder_params(self, scene: str) -> dict[str, Any]:
        from uavjax.encoder import identity

        cfg = _run_config(self.s, scene, MODEL_BY_KEY["ddpg_depth"])
        return {"identity": identity(cfg.env, cfg.encoder), "path": cfg.encoder.path}

    def _train_argv(self, scene: str, seed: int, m: Model, *, paths: bool = True
                    ) -> list[str]:
        argv = ["--scene", scene, "--algo", m.algo, "--obs", m.obs, "--seed", str(seed),
                "--total-episodes", str(self.s.episodes)]
        if self.s.num_envs is not None:
            argv += ["--num-envs", str(self.s.num_envs)]
        if paths:
            if m.hitl:
                argv += ["--avoidance", f"classifier:{self.classifier_dir(scene, seed)}"]
            if m.obs == "depth":
                argv += ["--encoder", str(self.encoder_dir(scene))]
            argv += ["--run-dir", str(self.run_dir(scene, seed, m.key))]
        if self.s.config is not None:
            argv += ["--config", str(self.s.config)]
        if paths:
            argv.append("--no-progress")
            argv.append(f"train.eval_trials={self.s.trials}")
        if self.s.warmup_steps is not None:  # before the overrides: one of them wins
            argv.append(f"train.warmup_steps={self.s.warmup_steps}")
        return argv + list(self.s.train_overrides)

    def _train_params(self, scene: str, seed: int, m: Model) -> dict[str, Any]:
        return {"argv": self._train_argv(scene, seed, m, paths=False),
                "hitl": m.hitl,
                "config_sha": None if self.s.config is None else _file_sha(self.s.config)}

    def _collect_groups(self) -> list[int]:
        n = len(self.s.sources)
        g = self.s.groups
        return [g // n + (1 if i < g % n else 0) for i in range(n)]

    def _collect_params(self, scene: str, seed: int) -> dict[str, Any]:
        return {"sources": list(self.s.sources), "configs": [
            config_lib.to_dict(_collect_config(self.s, g, 2 * seed + i))
            for i, g in enumerate(self._collect_groups())]}

    def _collect_command(self, scene: str, seed: int) -> str:
        parts = []
        for i, (key, g) in enumerate(zip(self.s.sources, self._collect_groups(),
                                         strict=True)):
            parts.append(f"python -m uavjax.collect {self.run_dir(scene, seed, key)} "
                         f"--groups {g} --seed {2 * seed + i}")
        return " ; ".join(parts) + (" ; then merged into one dataset" if len(parts) > 1
                                    else "")

    def _matching_labels(self, scene: str, seed: int) -> Path | None:
        """The ``--labels`` file written for this (scene, seed)'s dataset, if any."""
        meta = _read_json(self.dataset_dir(scene, seed) / "meta.json") or {}
        for path in self.s.labels:
            if _label_header(path).get("dataset") == meta.get("id"):
                return path
        return None

    def _label_params(self, scene: str, seed: int) -> dict[str, Any]:
        path = self._matching_labels(scene, seed)
        if path is not None:
            return {"file": _file_sha(path)}
        return {"expert": dataclasses.asdict(_expert_rule(self.s))}

    def _label_command(self, scene: str, seed: int) -> str:
        path = self._matching_labels(scene, seed) if (
            self.dataset_dir(scene, seed) / "meta.json").is_file() else None
        if path is not None:
            return f"(a person's labels: {path})"
        return (f"python -m uavjax.label {self.dataset_dir(scene, seed)} --expert "
                f"--labels {self.labels_path(scene, seed)}")

    # ----------------------------------------------------------------- actions

    def _do_picture(self, st: Stage, d: Path) -> dict[str, Any]:
        cfg = _run_config(self.s, st.scene, MODEL_BY_KEY["ddpg_sensors"])
        plot_scene_picture(cfg.env.scene, d / "scene.png")
        return {"png": "scene.png"}

    def _do_encoder(self, st: Stage, d: Path) -> dict[str, Any]:
        from uavjax.encoder import encoder_info, resolve_encoder

        cfg = _run_config(self.s, st.scene, MODEL_BY_KEY["ddpg_depth"])
        src = resolve_encoder(cfg.env, cfg.encoder, progress=False)
        shutil.copytree(src, d / "encoder")
        info = encoder_info(d / "encoder")
        keep = ("height", "width", "heldout_mse", "baseline_mse", "train_mse")
        return {"source": str(src), **{k: info[k] for k in keep if k in info}}

    def _do_train(self, st: Stage, d: Path) -> dict[str, Any]:
        from uavjax import train

        m = MODEL_BY_KEY[st.model]
        run = d / "run"
        if (run / "config.yaml").is_file():
            argv = ["--resume", "--run-dir", str(run), "--no-progress"]
        else:
            shutil.rmtree(run, ignore_errors=True)
            argv = self._train_argv(st.scene, st.seed, m)
        print("python -m uavjax.train " + shlex.join(argv), flush=True)
        code = train.main(argv)
        if code == EXIT_INTERRUPTED:
            raise KeyboardInterrupt
        if code:
            raise StageError(f"python -m uavjax.train exited with code {code}")
        ev = _read_json(run / "eval.json") or {}
        keep = ("sr", "weighted_ass", "episodes", "env_steps", "train_wall_s")
        return {k: ev.get(k) for k in keep}

    def _do_evaluate(self, st: Stage, d: Path) -> dict[str, Any]:
        from uavjax.evaluate import evaluate_run

        run = self.run_dir(st.scene, st.seed, st.model)
        r = evaluate_run(run, self.s.trials, out=d / "eval")
        r.pop("files", None)
        r.pop("markdown_row", None)
        return r

    def _do_collect(self, st: Stage, d: Path) -> dict[str, Any]:
        from uavjax.collect import collect, load_dataset

        log = _stage_log
        parts = []
        for i, (key, g) in enumerate(zip(self.s.sources, self._collect_groups(),
                                         strict=True)):
            ccfg = _collect_config(self.s, g, 2 * st.seed + i)
            out = d / f"from_{key}" if len(self.s.sources) > 1 else d / "dataset"
            path = collect(self.run_dir(st.scene, st.seed, key), out, ccfg,
                           overwrite=True, log=log)
            parts.append((key, load_dataset(path)))
        if len(parts) > 1:
            merge_datasets([p for _, p in parts], d / "dataset", seed=st.seed,
                           labels=[k for k, _ in parts])
            for _, p in parts:
                shutil.rmtree(p.path, ignore_errors=True)
        ds = load_dataset(d / "dataset")
        return {"id": ds.id, "groups": ds.num_groups,
                "near_groups": int(ds.meta.get("near_groups", 0)),
                "env_steps_flown": ds.meta.get("env_steps_flown"),
                "sources": {k: p.num_groups for k, p in parts}}

    def _do_label(self, st: Stage, d: Path) -> dict[str, Any]:
        from uavjax.collect import load_dataset
        from uavjax.label import expert_labels, read_labels, write_labels_file

        ds = load_dataset(self.dataset_dir(st.scene, st.seed))
        out = d / "labels.jsonl"
        given = self._matching_labels(st.scene, st.seed)
        if given is not None:
            log = read_labels(given, ds)  # checks it is whole and of this dataset
            shutil.copyfile(given, out)
            labels, source = log.labels, f"file:{given}"
        else:
            rule = _expert_rule(self.s)
            labels = expert_labels(ds, rule)
            write_labels_file(out, ds, labels, f"expert:{rule.rule}", overwrite=True)
            source = f"expert:{rule.rule}"
        counts = {k: sum(v == k for v in labels.values())
                  for k in ("avoidance", "normal", "skip")}
        print(f"labels ({source}): {counts} of {ds.num_groups} groups", flush=True)
        return {"source": source, "groups": ds.num_groups, **counts}

    def _do_classifier(self, st: Stage, d: Path) -> dict[str, Any]:
        from uavjax.classifier import save_classifier, train_classifier
        from uavjax.collect import load_dataset
        from uavjax.label import label_targets, read_labels

        ds = load_dataset(self.dataset_dir(st.scene, st.seed))
        labels_path = self.labels_path(st.scene, st.seed)
        log = read_labels(labels_path, ds)
        y = label_targets(log.labels, ds.num_groups)
        cfg = _classifier_config(self.s, st.seed)
        try:
            params, report = train_classifier(ds.arrays["features"], y,
                                              ds.arrays["episode"], cfg)
        except ConfigError as e:
            raise StageError(f"classifier: {e} (collect more groups: a larger --budget "
                             "or collect.groups=N)") from None
        meta = {"history": int(ds.meta["history"]),
                "feature_size": int(ds.meta["feature_size"]),
                "feature_names": ds.meta.get("feature_names"), "dataset": ds.id,
                "dataset_path": str(ds.path.resolve()),
                "labels": str(labels_path.resolve()),
                "labels_source": log.header.get("source"),
                "labelled": int((y >= 0).sum()), **report}
        save_classifier(d / "classifier", params, cfg, meta, overwrite=True)
        for part in ("train", "heldout"):
            if part in report:
                m = report[part]
                print(f"{part}: accuracy {m['accuracy']:.3f}, precision "
                      f"{m['precision']:.3f}, recall {m['recall']:.3f}, F1 "
                      f"{m['f1']:.3f} ({m['n']} groups)", flush=True)
        return {k: v for k, v in report.items()}


def _label_header(path: Path) -> dict[str, Any]:
    try:
        with Path(path).open() as f:
            head = json.loads(f.readline())
    except (OSError, ValueError):
        return {}
    return head if isinstance(head, dict) else {}


def _stage_log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- datasets


def merge_datasets(parts: Sequence[Any], out: Path, *, seed: int,
                   labels: Sequence[str]) -> Path:
    """Writes one dataset of the groups of several (same scene and features), shuffled.

    Episode numbers are offset so they stay unique (the classifier holds out whole
    episodes); ``source [G]`` says which part each group came from (``meta.sources``).

    Raises:
      ConfigError: the parts were flown in different scenes or have other features.
    """
    from uavjax.collect import dataset_scene, scene_arrays, write_dataset

    first = parts[0]
    for p in parts[1:]:
        for key in ("scene_sha256", "history", "feature_size"):
            if p.meta.get(key) != first.meta.get(key):
                raise ConfigError(f"merge: {p.path} and {first.path} differ in {key}")
    names = [k for k in first.arrays if all(k in p.arrays for p in parts)]
    arrays = {k: np.concatenate([p.arrays[k] for p in parts]) for k in names
              if k != "episode"}
    episodes, offset = [], 0
    for p in parts:
        e = p.arrays["episode"].astype(np.int64)
        episodes.append(e + offset)
        offset += int(e.max()) + 1 if e.size else 0
    arrays["episode"] = np.concatenate(episodes)
    arrays["source"] = np.concatenate(
        [np.full(p.num_groups, i, np.int8) for i, p in enumerate(parts)])
    perm = np.random.default_rng(seed).permutation(len(arrays["episode"]))
    arrays = {k: v[perm] for k, v in arrays.items()}
    meta = {k: v for k, v in first.meta.items()
            if k not in ("format", "id", "groups_sha256", "scene_file_sha256")}
    meta.update({
        "groups": int(len(perm)),
        "near_groups": int(sum(int(p.meta.get("near_groups", 0)) for p in parts)),
        "env_steps_flown": int(sum(int(p.meta.get("env_steps_flown", 0)) for p in parts)),
        "algo": "+".join(str(p.meta.get("algo")) for p in parts),
        "source_runs": [p.meta.get("source_run") for p in parts],
        "sources": [{"label": lab, "run": p.meta.get("source_run"),
                     "algo": p.meta.get("algo"), "groups": p.num_groups,
                     "checkpoint_step": p.meta.get("checkpoint_step"),
                     "collect": p.meta.get("collect")}
                    for lab, p in zip(labels, parts, strict=True)],
    })
    scene = (scene_arrays(dataset_scene(first)[0]) if "scene_file_sha256" in first.meta
             else None)
    return write_dataset(out, arrays, meta, scene=scene, overwrite=True)


# --------------------------------------------------------------------------- figures


def plot_scene_picture(scene_cfg: Any, out: Path, *, num_targets: int = 40,
                       seed: int = 0) -> Path:
    """Fig. 6: the top-down map and a 3-D view of the scene *as the env builds it*
    (scene key 0), with the start and a sample of targets."""
    import jax
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavjax.plot_scene import draw_3d, draw_top
    from uavjax.plots import save_figure
    from uavjax.scenes import make_scene_fn, sample_target

    scene = jax.jit(make_scene_fn(scene_cfg))(jax.random.key(0))
    keys = jax.random.split(jax.random.key(seed), num_targets)
    targets = np.asarray(jax.jit(jax.vmap(sample_target, (None, 0)))(scene, keys))
    start = np.asarray(scene.start)
    fig = plt.figure(figsize=(15, 6.5))
    ax_top = fig.add_subplot(1, 2, 1)
    mappable = draw_top(ax_top, scene)
    ax_top.scatter(targets[:, 0], targets[:, 1], c="red", marker="x", s=25,
                   label="targets", zorder=3)
    ax_top.scatter([start[0]], [start[1]], c="orange", marker="*", s=160,
                   edgecolors="k", label="start", zorder=4)
    ax_top.legend(loc="upper right", fontsize=8)
    fig.colorbar(mappable, ax=ax_top, fraction=0.04, label="obstacle height (m)")
    ax_top.set_title(f"{scene_cfg.name}: top-down map")
    ax_3d = fig.add_subplot(1, 2, 2, projection="3d")
    draw_3d(ax_3d, scene)
    ax_3d.scatter(targets[:, 0], targets[:, 1], targets[:, 2], c="red", marker="x",
                  s=15)
    ax_3d.scatter([start[0]], [start[1]], [start[2]], c="orange", marker="*", s=120)
    ax_3d.view_init(elev=35, azim=-60)
    ax_3d.set_title(f"{scene_cfg.name}: 3-D view")
    fig.tight_layout()
    return save_figure(fig, out)


def stack_pngs(paths: Sequence[Path], out: Path, title: str) -> Path:
    """Fig. 8: the models' trajectory pictures one above the other, in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavjax.plots import save_figure

    imgs = [plt.imread(p) for p in paths if Path(p).is_file()]
    if not imgs:
        fig, ax = plt.subplots(figsize=(8, 2))
        ax.text(0.5, 0.5, "no evaluation yet", ha="center", va="center", color="grey")
        ax.set_axis_off()
        ax.set_title(title)
        return save_figure(fig, out, dpi=100)
    width = max(im.shape[1] for im in imgs)
    head = 60
    total = sum(im.shape[0] for im in imgs) + head
    dpi = 100
    fig = plt.figure(figsize=(width / dpi, total / dpi))
    fig.suptitle(title, y=1 - 0.5 * head / total / 1.2, fontsize=16)
    top = total - head
    for im in imgs:
        h, w = im.shape[:2]
        ax = fig.add_axes((0, (top - h) / total, w / width, h / total))
        ax.imshow(im, interpolation="none")
        ax.set_axis_off()
        top -= h
    return save_figure(fig, out, dpi=dpi)


# --------------------------------------------------------------------------- report


def _mean_std(values: Sequence[float | None]) -> tuple[float | None, float | None, int]:
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return None, None, 0
    std = float(np.std(vals, ddof=1)) if len(vals) > 1 else None
    return float(np.mean(vals)), std, len(vals)


def _fmt(mean: float | None, std: float | None, digits: int) -> str:
    if mean is None:
        return "–"
    return f"{mean:.{digits}f}" + ("" if std is None else f" ± {std:.{digits}f}")


def scene_results(study: Study, scene: str) -> dict[str, Any]:
    """Every number of one scene: per model and seed, means and spreads, the paper's."""
    s = study.s
    models: dict[str, Any] = {}
    for m in MODELS:
        per_seed = {}
        for seed in range(s.seeds):
            rec = study.record(f"{scene}/s{seed}/eval_{m.key}")
            if rec is not None:
                per_seed[seed] = rec["result"]
        row: dict[str, Any] = {"model": m.label, "algo": m.algo, "obs": m.obs,
                               "hitl": m.hitl, "seeds": per_seed}
        for key in ("sr", "weighted_ass", "mean_steps", "collision_rate",
                    "out_of_range_rate", "timeout_rate", "mean_return"):
            mean, std, n = _mean_std([r.get(key) for r in per_seed.values()])
            row[key] = {"mean": mean, "std": std, "n": n}
        sr, ass = PAPER[scene][m.key]
        row["paper"] = {"sr": sr, "weighted_ass": ass}
        models[m.key] = row
    hitl = {}
    for seed in range(s.seeds):
        entry = {}
        for kind in ("collect", "label", "classifier"):
            rec = study.record(f"{scene}/s{seed}/{kind}")
            if rec is not None:
                entry[kind] = rec["result"]
        if entry:
            hitl[seed] = entry
    best_paper = max(v[0] for v in PAPER[scene].values())
    aims = {}
    for h, plain in PLAIN_OF.items():
        a, b = models[h]["sr"]["mean"], models[plain]["sr"]["mean"]
        aims[f"{h}_beats_{plain}"] = None if a is None or b is None else bool(a > b)
    td3h = models["td3_h_depth"]["sr"]["mean"]
    aims["td3_h_beats_paper_best"] = None if td3h is None else bool(td3h > best_paper)
    return {"models": models, "hitl": hitl, "paper_best_sr": best_paper, "aims": aims}


def _yes(x: bool | None) -> str:
    return "not yet measured" if x is None else ("yes" if x else "**no**")


def table_markdown(scene: str, res: Mapping[str, Any], s: Settings) -> str:
    """The paper's table for one scene, ours beside the paper's, plus failure modes."""
    models = res["models"]
    seeds = f"{s.seeds} seed{'s' if s.seeds > 1 else ''}"
    spread = " (mean ± sample standard deviation over seeds)" if s.seeds > 1 else ""
    budget = ("the paper's budget" if s.budget == 1 else
              f"budget {s.budget:g} × the paper's 1500")
    lines = [
        f"### {scene.capitalize()} (paper table {PAPER_TABLE[scene]})",
        "",
        f"{s.episodes} training episodes per model ({budget}), {seeds}, {s.trials} "
        f"evaluation trials{spread}.",
        "",
        "| Model | SR ↑ | Weighted-ASS ↓ | paper SR | paper Weighted-ASS |",
        "|---|---|---|---|---|",
    ]
    best_sr = max((r["sr"]["mean"] for r in models.values()
                   if r["sr"]["mean"] is not None), default=None)
    best_ass = min((r["weighted_ass"]["mean"] for r in models.values()
                    if r["weighted_ass"]["mean"] is not None), default=None)
    p_sr = max(r["paper"]["sr"] for r in models.values())
    p_ass = min(r["paper"]["weighted_ass"] for r in models.values())

    def bold(text, cond):
        return f"**{text}**" if cond else text

    def spread(key):  # bold a best value only where the models differ
        vals = {r[key]["mean"] for r in models.values() if r[key]["mean"] is not None}
        return len(vals) > 1

    if not spread("sr"):
        best_sr = None
    if not spread("weighted_ass"):
        best_ass = None

    for r in models.values():
        sr, ass, p = r["sr"], r["weighted_ass"], r["paper"]
        cells = [
            bold(_fmt(sr["mean"], sr["std"], 2),
                 sr["mean"] is not None and sr["mean"] == best_sr),
            bold(_fmt(ass["mean"], ass["std"], 1),
                 ass["mean"] is not None and ass["mean"] == best_ass),
            bold(f"{p['sr']:.2f}", p["sr"] == p_sr),
            bold(f"{p['weighted_ass']:.2f}", p["weighted_ass"] == p_ass),
        ]
        lines.append(f"| {r['model']} | " + " | ".join(cells) + " |")
    lines += ["", "| Model | Mean steps | Collision | Out of range | Time-out |",
              "|---|---|---|---|---|"]
    for r in models.values():
        lines.append(
            f"| {r['model']} | {_fmt(r['mean_steps']['mean'], None, 1)} | "
            f"{_fmt(r['collision_rate']['mean'], None, 2)} | "
            f"{_fmt(r['out_of_range_rate']['mean'], None, 2)} | "
            f"{_fmt(r['timeout_rate']['mean'], None, 2)} |")
    aims = res["aims"]

    def sr(key):
        return _fmt(models[key]["sr"]["mean"], None, 2)

    lines += [""]
    for h, plain in PLAIN_OF.items():
        lines.append(f"- {models[h]['model']} beats {models[plain]['model']} in SR: "
                     f"{_yes(aims[f'{h}_beats_{plain}'])} ({sr(h)} vs {sr(plain)})")
    lines.append(f"- TD3-H (depth) beats the paper's best SR ({res['paper_best_sr']:.2f}):"
                 f" {_yes(aims['td3_h_beats_paper_best'])} ({sr('td3_h_depth')})")
    for seed, entry in res["hitl"].items():
        bits = []
        if "collect" in entry:
            c = entry["collect"]
            bits.append(f"{c['groups']} groups ({c['near_groups']} near an obstacle)")
        if "label" in entry:
            lab = entry["label"]
            who = ("a person's label file" if lab["source"].startswith("file:")
                   else "the expert rule")
            bits.append(f"labels by {who}: {lab['avoidance']} avoidance, "
                        f"{lab['normal']} normal, {lab['skip']} skipped")
        held = entry.get("classifier", {}).get("heldout")
        if held:
            bits.append(f"classifier held-out accuracy {held['accuracy']:.2f}, "
                        f"F1 {held['f1']:.2f} ({held['n']} groups)")
        lines.append(f"- Human in the loop, seed {seed}: " + "; ".join(bits))
    return "\n".join(lines) + "\n"


CSV_FIELDS = ("scene", "model", "seeds", "sr_mean", "sr_std", "weighted_ass_mean",
              "weighted_ass_std", "paper_sr", "paper_weighted_ass", "mean_steps",
              "collision_rate", "out_of_range_rate", "timeout_rate", "sr_per_seed",
              "weighted_ass_per_seed")


def table_csv(scene: str, res: Mapping[str, Any]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)

    def num(x, digits=4):
        return "" if x is None else f"{x:.{digits}f}"

    for r in res["models"].values():
        seeds = r["seeds"]
        w.writerow([
            scene, r["model"], r["sr"]["n"], num(r["sr"]["mean"]), num(r["sr"]["std"]),
            num(r["weighted_ass"]["mean"], 2), num(r["weighted_ass"]["std"], 2),
            f"{r['paper']['sr']:.2f}", f"{r['paper']['weighted_ass']:.2f}",
            num(r["mean_steps"]["mean"], 2), num(r["collision_rate"]["mean"]),
            num(r["out_of_range_rate"]["mean"]), num(r["timeout_rate"]["mean"]),
            ";".join(num(v.get("sr")) for v in seeds.values()),
            ";".join(num(v.get("weighted_ass"), 2) for v in seeds.values()),
        ])
    return buf.getvalue()


def versions() -> dict[str, Any]:
    """Python, the main packages, the uavjax commit and the device."""
    from importlib import metadata

    out: dict[str, Any] = {"python": platform.python_version(),
                           "platform": platform.platform()}
    for pkg in ("uavjax", "jax", "jaxlib", "mujoco", "mujoco-mjx", "flax", "optax",
                "orbax-checkpoint", "numpy", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    repo = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10)
        out["uavjax_commit"] = head.stdout.strip() or None
        out["uavjax_dirty"] = bool(dirty.stdout.strip()) if head.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        out["uavjax_commit"] = out["uavjax_dirty"] = None
    out["device"] = device_description()
    return out


def device_description() -> dict[str, Any]:
    import jax

    devs = jax.devices()
    cpu = None
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    mem = None
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 2**20, 1)
                break
    return {"platform": devs[0].platform, "kind": devs[0].device_kind,
            "count": len(devs), "cpu": cpu or platform.processor() or None,
            "cpu_cores": os.cpu_count(), "memory_gib": mem}


def _device_line(dev: Mapping[str, Any]) -> str:
    if dev["platform"] == "cpu":
        return f"CPU ({dev['cpu_cores']} cores, {dev['cpu']})"
    return f"{dev['count']} × {dev['kind']} ({dev['platform']})"


def write_report(study: Study, wall_this_run: float,
                 ver: Mapping[str, Any] | None = None, jobs: int = 1) -> list[Path]:
    """Writes every result file of ``study.out`` from the stages done so far.

    ``ver``: :func:`versions` as at the start of the run (the commit the stages ran);
    ``jobs``: how many stages this run let run at once.
    """
    from uavjax.evaluate import read_reward_curve
    from uavjax.plots import plot_reward_curves

    s, out = study.s, study.out
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    everything: dict[str, Any] = {"settings": s.as_dict(), "scenes": {}}
    md_all = []
    for scene in s.scenes:
        res = scene_results(study, scene)
        everything["scenes"][scene] = res
        md = table_markdown(scene, res, s)
        md_all.append(md)
        for name, text in ((f"table_{scene}.md", md),
                           (f"table_{scene}.csv", table_csv(scene, res))):
            write_atomic(out / name, text)
            written.append(out / name)
        curves = {m.label: [read_reward_curve(study.run_dir(scene, seed, m.key)
                                              / "episodes.csv")
                            for seed in range(s.seeds)] for m in MODELS}
        written.append(plot_reward_curves(curves, out / f"ma_reward_{scene}.png",
                                          f"{scene}: ma-reward (paper fig. 7)"))
        written.append(stack_pngs(
            [study.eval_dir(scene, 0, m.key) / "trajectories.png" for m in MODELS],
            out / f"trajectories_{scene}.png",
            f"{scene}: evaluation flights, seed 0 (paper fig. 8)"))
        pic = study.picture(scene)
        if pic.is_file():
            shutil.copyfile(pic, out / f"scene_{scene}.png")
            written.append(out / f"scene_{scene}.png")
    write_atomic(out / "tables.md", "\n".join(md_all))
    written.append(out / "tables.md")

    stages = {}
    for st in study.stages:
        rec = study.record(st.id)
        stages[st.id] = None if rec is None else {
            "wall_s": rec.get("wall_s"), "cpu_s": rec.get("cpu_s"),
            "finished": rec.get("finished"),
            "device": rec.get("device"), "result": rec.get("result")}
    done_wall = sum((v or {}).get("wall_s") or 0.0 for v in stages.values())
    done_cpu = sum((v or {}).get("cpu_s") or 0.0 for v in stages.values())
    ver = dict(ver) if ver is not None else versions()
    everything.update({
        "stages": stages, "stages_done": sum(v is not None for v in stages.values()),
        "stages_total": len(stages), "wall_s_stages": done_wall,
        "cpu_s_stages": done_cpu,
        "wall_s_this_invocation": wall_this_run, "jobs_this_invocation": jobs,
        "versions": ver,
    })
    _write_json(out / "study.json", everything)
    devices = sorted({json.dumps(v["device"], sort_keys=True)
                      for v in stages.values() if v and v.get("device")})
    ver["stage_devices"] = [json.loads(d) for d in devices]
    _write_json(out / "versions.json", ver)

    runs = {}
    for st in study.stages:
        if st.kind == "train":
            path = study.run_dir(st.scene, st.seed, st.model) / "config.yaml"
            if path.is_file():
                runs[st.id] = yaml.safe_load(path.read_text())
    config_doc = {"command": "python -m uavjax.reproduce " + shlex.join(
        study_argv(s)), "study": s.as_dict(),
        "config_file": None if s.config is None else yaml.safe_load(
            s.config.read_text()), "runs": runs}
    write_atomic(out / "config.yaml", yaml.safe_dump(config_doc, sort_keys=False))
    written += [out / "study.json", out / "versions.json", out / "config.yaml"]
    return written


def study_argv(s: Settings) -> list[str]:
    """The flags that make this study (for the record)."""
    argv = ["--scene", ",".join(s.scenes) if s.scenes != SCENES else "all"]
    if s.seeds != 1:
        argv += ["--seeds", str(s.seeds)]
    if s.budget != 1:
        argv += ["--budget", f"{s.budget:g}"]
    if s.trials != 100:
        argv += ["--trials", str(s.trials)]
    argv += ["--out", str(s.out)]
    for p in s.labels:
        argv += ["--labels", str(p)]
    if s.config is not None:
        argv += ["--config", str(s.config)]
    if s.collect_from != "both":
        argv += ["--collect-from", s.collect_from]
    if s.num_envs is not None:
        argv += ["--num-envs", str(s.num_envs)]
    argv += list(s.train_overrides)
    for sec in OWN_SECTIONS:
        for k, v in getattr(s, sec).items():
            argv.append(f"{sec}.{k}={json.dumps(v) if not isinstance(v, str) else v}")
    return argv


# --------------------------------------------------------------------------- running


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """One progress line for the whole study on the terminal (rewritten in place), or
    plain lines elsewhere (a log file, CI): at each stage's start and end, and every
    ``every`` seconds while a training runs. Several stages may run at once
    (``--jobs``): the line then names each of them."""

    def __init__(self, total: int, stream=None, every: float = 60.0):
        self.total, self.every = total, every
        self.stream = stream if stream is not None else sys.stdout
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._stop: threading.Event | None = None
        self._thread: threading.Thread | None = None
        self._status = ""
        #: index -> (stage, poll, start time) of the stages running now
        self._running: dict[int, tuple[Stage, Callable[[], str | None] | None, float]] = {}
        self._run_lock = threading.Lock()

    def _write(self, text: str, *, keep: bool) -> None:
        with self._lock:
            if self.tty:
                self.stream.write("\r\033[K" + text + ("\n" if keep else ""))
                if keep and self._status:
                    self.stream.write(self._status)
            else:
                self.stream.write(text + "\n")
            self.stream.flush()

    def line(self, text: str) -> None:
        """A line that stays."""
        self._write(text, keep=True)

    def _set_status(self, text: str) -> None:
        self._status = text
        if self.tty:
            self._write(text, keep=False)

    def _status_text(self, *, polled: bool) -> str:
        now = time.perf_counter()
        with self._run_lock:
            running = sorted(self._running.items())
        parts = []
        for i, (st, poll, t_stage) in running:
            text = poll() if (polled and poll is not None) else None
            head = (f"stage {i}/{self.total}: {st.title}" if len(running) == 1
                    else f"{i}: {st.title}")
            parts.append(f"{head} — {text}, {_duration(now - t_stage)}" if text else
                         f"{head} …")
        lead = f"{len(running)} stages running: " if len(running) > 1 else ""
        clock = f" [{_duration(now - self.t0)}]"
        body = f"{lead}{'; '.join(parts)}"
        if self.tty:  # one line of the terminal, rewritten in place
            width = shutil.get_terminal_size().columns - len(clock) - 1
            if len(body) > width:
                body = body[:max(0, width - 1)] + "…"
        return body + clock

    def start(self, index: int, st: Stage, poll: Callable[[], str | None] | None = None
              ) -> None:
        """Stage ``index`` starts; ``poll()`` says how far it is (trainings)."""
        if not self.tty:
            self.line(f"stage {index}/{self.total}: {st.title} …")
        with self._run_lock:
            self._running[index] = (st, poll, time.perf_counter())
        self._set_status(self._status_text(polled=False))
        if self._thread is None:
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self._loop, args=(self._stop,),
                                            daemon=True)
            self._thread.start()

    def _loop(self, stop: threading.Event) -> None:
        last = time.perf_counter()
        while not stop.wait(1.0):
            with self._run_lock:
                running = dict(self._running)
            if not running:
                continue
            if self.tty:
                self._set_status(self._status_text(polled=True))
            elif (time.perf_counter() - last >= self.every
                  and any(poll is not None for _, poll, _ in running.values())):
                self.line(self._status_text(polled=True))
                last = time.perf_counter()

    def end(self, index: int, st: Stage, text: str) -> None:
        """Stage ``index`` ended; ``text`` says how."""
        with self._run_lock:
            self._running.pop(index, None)
        if not self._running and self._stop is not None:
            self._stop.set()
            self._thread.join()
            self._stop = self._thread = None
        self._status = self._status_text(polled=False) if self._running else ""
        self.line(f"stage {index}/{self.total}: {st.title}: {text} "
                  f"[{_duration(time.perf_counter() - self.t0)}]")


@contextlib.contextmanager
def _logged(path: Path) -> Iterator[None]:
    """Sends Python's stdout and stderr to ``path`` (appending) while a stage runs."""
    with path.open("a", buffering=1) as f, contextlib.redirect_stdout(f), \
            contextlib.redirect_stderr(f):
        yield


def _episodes_poll(run: Path, total: int) -> Callable[[], str | None]:
    path = run / "episodes.csv"

    def poll() -> str | None:
        try:
            with path.open("rb") as f:
                n = max(0, sum(1 for _ in f) - 1)
        except OSError:
            return None
        return f"{min(n, total)}/{total} episodes"

    return poll


def _last_lines(path: Path, n: int = 3) -> str:
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return " | ".join(lines[-n:])


def _summary_of(st: Stage, result: Mapping[str, Any]) -> str:
    if st.kind == "evaluate":
        ass = result.get("weighted_ass")
        return (f"SR {result['sr']:.2f}, weighted ASS "
                f"{'–' if ass is None else f'{ass:.1f}'}")
    if st.kind == "train":
        return f"{result.get('episodes')} episodes, {result.get('env_steps')} env steps"
    if st.kind == "collect":
        return f"{result['groups']} groups ({result['near_groups']} near)"
    if st.kind == "label":
        return f"{result['avoidance']} avoidance / {result['normal']} normal"
    if st.kind == "classifier" and "heldout" in result:
        return f"held-out F1 {result['heldout']['f1']:.2f}"
    return ""


def prepare_stage_dir(study: Study, st: Stage, state: str) -> Path:
    """The stage's directory, emptied unless the stage resumes."""
    d = study.dir(st.id)
    if state != "resume":
        shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True, exist_ok=True)
    return d


def run_stage(study: Study, st: Stage, state: str, *, prepared: bool = False
              ) -> dict[str, Any]:
    """Runs one stage in its directory and writes its ``DONE.json``
    (``prepared``: :func:`prepare_stage_dir` was called already)."""
    import gc

    import jax

    d = study.dir(st.id) if prepared else prepare_stage_dir(study, st, state)
    fp = study.fingerprint(st)
    inputs = {dep: study.record(dep)["run_id"] for dep in st.deps}
    started = _read_json(d / STAGE_FILE) if state == "resume" else None
    attempts = list((started or {}).get("attempts", []))
    attempts.append({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "wall_s": None,
                     "cpu_s": None})
    _write_json(d / STAGE_FILE, {"fingerprint": fp, "inputs": inputs,
                                 "attempts": attempts, "params": st.params()})
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        with _logged(d / LOG_FILE):
            print(f"=== {st.title} ({time.strftime('%Y-%m-%d %H:%M:%S')}) ===",
                  flush=True)
            result = st.action(st, d)
    finally:
        attempts[-1]["wall_s"] = time.perf_counter() - t0
        attempts[-1]["cpu_s"] = time.process_time() - c0
        _write_json(d / STAGE_FILE, {"fingerprint": fp, "inputs": inputs,
                                     "attempts": attempts, "params": st.params()})
        study.forget()  # a redone stage may change what later stages depend on
        gc.collect()
        jax.clear_caches()
    wall = sum(a["wall_s"] or 0.0 for a in attempts)
    cpu = sum(a.get("cpu_s") or 0.0 for a in attempts)
    rec = {"fingerprint": fp, "inputs": inputs, "run_id": uuid.uuid4().hex,
           "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "wall_s": wall,
           "cpu_s": cpu,
           "attempts": len(attempts), "device": device_description(), "result": result}
    _write_json(d / DONE_FILE, rec)
    return rec


def print_plan(study: Study, stream) -> None:
    s = study.s
    stream.write(
        f"study: scenes {', '.join(s.scenes)}; {s.seeds} seed(s); {s.episodes} episodes "
        f"per model (budget {s.budget:g}); {s.groups} groups per scene and seed from "
        f"{' + '.join(s.sources)}; {s.trials} trials; results in {study.out}\n")
    selected = {st.id for st in study.selected()}
    for i, st in enumerate(study.stages, start=1):
        state, why = study.status(st) if st.id in selected else ("skip", "--stop-after")
        stream.write(f"{i:3d}. [{state:6s}] {st.title}" + (f" ({why})" if why else "")
                     + "\n")
        if st.command is not None and state != "done":
            stream.write(f"       {st.command()}\n")


def _failure_message(e: BaseException, log: Path) -> str:
    """One line for a failed stage; the traceback of an unexpected error goes to its
    log."""
    msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    if not isinstance(e, StageError | ConfigError):
        import traceback

        with log.open("a") as f:
            traceback.print_exception(e, file=f)
        return f"{type(e).__name__}: {msg}"
    return msg + (f" (last lines: {_last_lines(log)})" if isinstance(e, StageError)
                  else "")


def _stage_worker(settings: Settings, stage_id: str, state: str, cache: Path | None,
                  conn) -> None:
    """Runs one stage in a process of its own (``--jobs``); sends ``None`` or the
    failure's one line through ``conn``."""
    with _sigterm_interrupts(), _compile_cache(cache):
        study = Study(settings)
        st = study.by_id[stage_id]
        d = prepare_stage_dir(study, st, state)
        # What the libraries print outside Python (XLA, a crash) goes to the log too.
        fd = os.open(d / LOG_FILE, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        try:
            run_stage(study, st, state, prepared=True)
            conn.send(None)
        except KeyboardInterrupt:
            sys.exit(EXIT_INTERRUPTED)
        except Exception as e:
            conn.send(_failure_message(e, d / LOG_FILE))
            sys.exit(EXIT_FAILED)


class _Workers:
    """Up to ``jobs`` stages at once, each in a spawned process (JAX does not survive a
    fork); ``finished()`` waits for the next to end."""

    def __init__(self, study: Study, cache: Path | None):
        import multiprocessing as mp

        self.study, self.cache = study, cache
        self.ctx = mp.get_context("spawn")
        self.running: dict[str, tuple[Any, Any]] = {}  # stage id -> (process, conn)

    def start(self, st: Stage, state: str) -> None:
        recv, send = self.ctx.Pipe(duplex=False)
        proc = self.ctx.Process(target=_stage_worker, name=f"uavjax stage {st.id}",
                                args=(self.study.s, st.id, state, self.cache, send))
        proc.start()
        send.close()
        self.running[st.id] = (proc, recv)

    def finished(self) -> list[tuple[str, str | None]]:
        """Waits until at least one stage ends; ``(stage id, None or its failure)``."""
        from multiprocessing.connection import wait

        wait([proc.sentinel for proc, _ in self.running.values()])
        done = []
        for sid, (proc, conn) in list(self.running.items()):
            if proc.is_alive():
                continue
            proc.join()
            msg = conn.recv() if conn.poll() else None
            conn.close()
            del self.running[sid]
            if proc.exitcode == EXIT_INTERRUPTED:
                raise KeyboardInterrupt
            if proc.exitcode != 0 and msg is None:
                msg = f"its process exited with code {proc.exitcode}"
            done.append((sid, msg))
        return done

    def stop(self, grace: float = 120.0) -> None:
        """Asks every running stage to stop (SIGTERM: a training keeps its checkpoint)
        and waits for them, then kills what is left."""
        for proc, _ in self.running.values():
            if proc.is_alive():
                proc.terminate()
        deadline = time.monotonic() + grace
        for proc, conn in self.running.values():
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()
        self.running.clear()


def run_study(study: Study, *, stream=None, progress_every: float = 60.0, jobs: int = 1,
              cache: Path | None = None) -> int:
    """Runs every stage not done yet and writes the results. Returns the exit code.

    ``jobs == 1``: the stages run one after another in this process, in plan order.
    ``jobs > 1``: up to ``jobs`` stages whose inputs are done run at once, each in a
    process of its own (``cache``: the compilation cache those processes use); a failed
    stage stops new ones from starting and the running ones finish.
    """
    stream = stream if stream is not None else sys.stdout
    stages = study.selected()
    total = len(study.stages)
    index = {st.id: i for i, st in enumerate(study.stages, start=1)}
    t0 = time.perf_counter()
    ver = versions()
    prog = Progress(total, stream, every=progress_every)
    states = {st.id: study.status(st)[0] for st in stages}
    done = sum(v == "done" for v in states.values())
    todo = len(stages) - done
    if todo == 0:
        prog.line(f"all {len(stages)} stages already done; rewriting the results")
    else:
        prog.line(f"{done} of {len(stages)} stages already done; {todo} to run "
                  f"(results in {study.out}" + (f"; up to {jobs} at once" if jobs > 1
                                                else "") + ")")
    code = 0
    workers = _Workers(study, cache) if jobs > 1 else None
    pending = [st for st in stages if states[st.id] != "done"]
    scenes_left = {sc: sum(st.scene == sc for st in pending) for sc in study.s.scenes}

    def begin(st: Stage, state: str, why: str) -> None:
        poll = (_episodes_poll(study.dir(st.id) / "run", study.s.episodes)
                if st.kind == "train" else None)
        prog.start(index[st.id], st, poll)
        notes[st.id] = {"resume": " (resuming)", "redo": f" (redo: {why})"}.get(state, "")

    def ended(st: Stage, failure: str | None) -> None:
        nonlocal code
        i = index[st.id]
        if failure is not None:
            prog.end(i, st, "FAILED")
            print(f"error: stage {i}/{total} ({st.title}) failed: {failure}; see "
                  f"{study.dir(st.id) / LOG_FILE}", file=sys.stderr)
            code = EXIT_FAILED
            return
        rec = study.record(st.id) or {"wall_s": 0.0, "result": {}}
        summary = _summary_of(st, rec["result"])
        prog.end(i, st, f"done in {_duration(rec['wall_s'])}{notes[st.id]}"
                 + (f" — {summary}" if summary else ""))
        scenes_left[st.scene] -= 1
        if scenes_left[st.scene] == 0 and any(scenes_left.values()):
            write_report(study, time.perf_counter() - t0, ver, jobs)  # a scene is complete

    def ready() -> list[tuple[Stage, str, str]]:
        """The pending stages not running whose inputs are done, with their states."""
        study.forget()
        running = set() if workers is None else set(workers.running)
        unfinished = {p.id for p in pending}
        out = []
        for st in pending:
            if st.id in running:
                continue
            state, why = study.status(st)
            if state != "wait":
                out.append((st, state, why))
            elif not unfinished.intersection(st.deps):
                raise StageError(f"{st.title}: {why} (a stage it needs did not finish)")
        return out

    notes: dict[str, str] = {}
    try:
        # After a failure no stage starts; the running ones (--jobs) end first.
        while (pending and code == 0) or (workers is not None and workers.running):
            if code == 0 and workers is None:
                st, state, why = ready()[0]
                begin(st, state, why)
                try:
                    run_stage(study, st, state)
                    failure = None
                except KeyboardInterrupt:
                    prog.end(index[st.id], st, "interrupted")
                    raise
                except Exception as e:
                    failure = _failure_message(e, study.dir(st.id) / LOG_FILE)
                pending.remove(st)
                ended(st, failure)
                continue
            if code == 0:
                startable = ready()
                if not startable and not workers.running:
                    raise StageError("no stage can start (a dependency cycle)")
                # the depth encoders first: every depth training waits for its scene's
                startable.sort(key=lambda r: r[0].kind != "encoder")
                for st, state, why in startable[:max(0, jobs - len(workers.running))]:
                    begin(st, state, why)
                    workers.start(st, state)
            for sid, failure in workers.finished():
                st = study.by_id[sid]
                pending.remove(st)
                ended(st, failure)
    except KeyboardInterrupt:
        if workers is not None:
            for sid in list(workers.running):
                prog.end(index[sid], study.by_id[sid], "interrupted")
            workers.stop()
        print("\ninterrupted; run the same command again to resume", file=sys.stderr)
        code = EXIT_INTERRUPTED
    except StageError as e:
        print(f"error: {e}", file=sys.stderr)
        code = EXIT_FAILED
    finally:
        if workers is not None and workers.running:
            workers.stop()
        write_report(study, time.perf_counter() - t0, ver, jobs)
    if code == 0:
        stream.write("\n" + (study.out / "tables.md").read_text())
        unmatched = [p for p in study.s.labels if not any(
            study._matching_labels(sc, sd) == p for sc in study.s.scenes
            for sd in range(study.s.seeds))]
        for p in unmatched:
            print(f"warning: --labels {p} names a dataset of none of this study's "
                  "(scene, seed) pairs; it was not used", file=sys.stderr)
        stream.write(f"\nresults in {study.out} ({_duration(time.perf_counter() - t0)} "
                     "this run)\n")
    stream.flush()
    return code


# --------------------------------------------------------------------------- CLI


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block) and exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m uavjax.reproduce",
                description="Reproduce the paper's study (tables 1–3, figures 6–8) in "
                "one command: train, collect, label, classifier, -H models, evaluate.",
                epilog="Overrides KEY=VALUE after the flags: train./agent./env./encoder. "
                "go to training; collect.FIELD, classifier.FIELD and label.rule|"
                "lookahead|climb to those steps. Rerun the same command to resume.")
    p.add_argument("--scene", default="urban",
                   help="urban | rural | forest | all, or a comma list (default urban)")
    p.add_argument("--seeds", type=int, default=1,
                   help="repeat every model over seeds 0..N-1 (default 1)")
    p.add_argument("--budget", type=float, default=1.0,
                   help="scale of the paper's training length (1500 episodes) and "
                   "collection (2000 groups); default 1")
    p.add_argument("--trials", type=int, default=100,
                   help="evaluation trials per model (default 100)")
    p.add_argument("--out", type=Path, default=Path("results"),
                   help="results folder (default results/)")
    p.add_argument("--labels", type=Path, action="append", default=[], metavar="FILE",
                   help="a person's label file (python -m uavjax.label) for a dataset "
                   "of this study, used instead of the expert rule; repeat for several")
    p.add_argument("--config", type=Path, help="YAML passed to every training (--config)")
    p.add_argument("--num-envs", type=int,
                   help="envs stepped together in every training (default 64)")
    p.add_argument("--collect-from", default="both", choices=("both", "ddpg", "td3"),
                   help="the depth baseline(s) flown to collect groups (default both)")
    p.add_argument("--stop-after", choices=PHASES,
                   help="stop after this step of each timeline (e.g. collect, to label "
                   "the groups by hand before the rest)")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="run up to N stages at once whose inputs are done, each in a "
                   "process of its own (default 1: one after another). On a GPU, 6-8 "
                   "trainings share it well; on a 2-core CPU, 1")
    p.add_argument("--dry-run", action="store_true", help="print the plan and exit")
    p.add_argument("--no-compile-cache", action="store_true",
                   help="do not keep compiled programs in OUT/.jax_cache (the evaluation "
                   "of a model and other seeds reuse its training's compilations)")
    p.add_argument("--progress-every", type=float, default=60.0, metavar="S",
                   help="off a terminal: a progress line every S seconds in trainings")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    return p


def parse_settings(args: argparse.Namespace) -> Settings:
    """Settings from the parsed flags (one-line ConfigErrors for bad values)."""
    names = [x.strip() for x in args.scene.split(",") if x.strip()]
    scenes = SCENES if names == ["all"] else tuple(names)
    bad = [x for x in scenes if x not in SCENES]
    if bad or not scenes:
        raise ConfigError(f"--scene: {bad[0] if bad else args.scene!r} is not one of "
                          "urban, rural, forest, all (the paper's scenes)")
    if len(set(scenes)) != len(scenes):
        raise ConfigError(f"--scene: {args.scene!r} names a scene twice")
    if args.seeds < 1:
        raise ConfigError(f"--seeds: must be >= 1, got {args.seeds}")
    if not (args.budget > 0 and math.isfinite(args.budget)):
        raise ConfigError(f"--budget: must be > 0, got {args.budget}")
    if args.trials < 1:
        raise ConfigError(f"--trials: must be >= 1, got {args.trials}")
    if args.num_envs is not None and args.num_envs < 1:
        raise ConfigError(f"--num-envs: must be >= 1, got {args.num_envs}")
    if args.jobs < 1:
        raise ConfigError(f"--jobs: must be >= 1, got {args.jobs}")
    if args.progress_every <= 0:
        raise ConfigError(f"--progress-every: must be > 0, got {args.progress_every}")
    if args.config is not None and not args.config.is_file():
        raise ConfigError(f"--config: no such file: {args.config}")
    for path in args.labels:
        if not path.is_file():
            raise ConfigError(f"--labels: no such file: {path}")
    if args.out.exists() and not args.out.is_dir():
        raise ConfigError(f"--out: {args.out} exists and is not a directory")
    train, own = split_overrides(args.overrides)
    return Settings(
        scenes=scenes, seeds=args.seeds, budget=args.budget, trials=args.trials,
        out=args.out.resolve(), labels=tuple(p.resolve() for p in args.labels),
        config=None if args.config is None else args.config.resolve(),
        train_overrides=tuple(train), collect=own["collect"],
        classifier=own["classifier"], label=own["label"],
        collect_from=args.collect_from, stop_after=args.stop_after,
        num_envs=args.num_envs)


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """One study at a time in a results folder (an advisory lock)."""
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    with (out / ".lock").open("w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ConfigError(f"--out: {out} is in use by another reproduce run"
                              ) from None
        f.write(f"{os.getpid()}\n")
        f.flush()
        yield


@contextlib.contextmanager
def _compile_cache(path: Path | None) -> Iterator[None]:
    """JAX's persistent compilation cache in ``path`` while the study runs, unless the
    user set one (``JAX_COMPILATION_CACHE_DIR``) or ``path`` is None.

    An evaluation compiles the very programs its training compiled at its end (the same
    env, the same final parameters), and other seeds the same training chunk, so a cache
    saves about a third of a tiny study's time and every later seed's compilations.
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    before = jax.config.jax_compilation_cache_dir
    if path is None or before:
        yield
        return
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    cc.reset_cache()  # a cache set up (off) by an earlier compilation reads it anew
    try:
        yield
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
        cc.reset_cache()


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """SIGTERM (a scheduler's kill) stops the study as Ctrl-C does: the training
    running then keeps its checkpoints, the results are written, a rerun resumes."""
    import signal

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit code."""
    try:
        args = build_parser().parse_intermixed_args(argv)
    except SystemExit as e:  # --help (0) or a bad flag (2, one line already printed)
        return int(e.code or 0)
    try:
        settings = parse_settings(args)
        validate(settings)
        study = Study(settings)
        if args.dry_run:
            print_plan(study, sys.stdout)
            return 0
        if args.jobs > 1:  # stages share the GPU: none may take most of its memory
            os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
        cache = None if args.no_compile_cache else settings.out / ".jax_cache"
        with _locked(settings.out), _sigterm_interrupts(), _compile_cache(cache):
            return run_study(study, progress_every=args.progress_every, jobs=args.jobs,
                             cache=cache)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
