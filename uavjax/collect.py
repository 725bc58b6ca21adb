"""``python -m uavjax.collect RUN_DIR``: groups of 5 steps for the avoidance classifier.

The first step of the human-in-the-loop timeline (SPEC §9, paper fig. 5): fly a trained
baseline policy and record *groups* of ``history`` (5) consecutive steps, each with the
classifier's inputs — the 5 feature vectors the env keeps in ``SimState.history`` — and
what a person needs to judge it: positions, headings, velocities, the target, the range
readings, the forward depth frames, the obstacles near the path and the path before it.

How groups are drawn:

1. ``num_envs`` UAVs fly the run's deterministic actor plus uniform exploration noise
   ``U(−noise, noise)`` (the paper's training noise by default), with auto-reset, in
   jitted chunks of ``chunk_steps`` steps.
2. Every ``stride`` steps of an episode ends a candidate window (non-overlapping by
   default); a window never spans two episodes, so all 5 feature vectors are real steps.
3. Candidates are *near* when a horizontal range sensor reads less than ``near_range`` at
   the window's last step. A share ``near_fraction`` of the groups is drawn from the near
   ones (obstacles ahead are rare in open flight but are what the classifier must
   recognise), the rest from the others; flying stops once both strata can be filled,
   or after ``max_env_steps`` (then the groups there are are taken, with a note).

A dataset is a directory (written to a temporary sibling, then renamed into place):

* ``groups.npz``: ``features [G, 5, F]`` (float32, the classifier's input: the
  observation's features, then the range along the target's bearing with
  ``avoidance.bearing_reading``, as ``feature_names`` in ``meta.json`` says),
  ``positions``, ``headings``, ``velocities`` ``[G, 5, 3]``, ``targets [G, 3]``,
  ``ranges [G, 5, 12]`` (m), ``depth [G, 5, H, W]`` (uint8, 255 = nothing within
  ``depth_max``; absent with ``--no-depth``), ``trail [G, K, 3]`` (the positions before
  the group, NaN before the episode began), the nearby obstacles (``box_center [G, B, 3]``,
  ``box_half [G, B, 3]``, ``box_valid [G, B]``, ``cyl_center [G, C, 2]``,
  ``cyl_radius [G, C]``, ``cyl_height [G, C]``, ``cyl_valid [G, C]``), ``episode [G]``
  (a unique episode number), ``step [G]`` (the episode step of the group's last step) and
  ``near [G]`` (bool, the stratum);
* ``meta.json``: the format tag, the dataset ``id`` (the first 16 hex digits of the
  SHA-256 of ``groups.npz``: label files name it, so labels of another dataset are a
  one-line error), the source run, its whole config, the scene and a hash of its arrays,
  the sizes, the collection settings and the feature names;
* ``scene.npz``: the whole scene the groups were flown in (every field of
  :class:`uavjax.scenes.Scene`), for the expert labeller. Rebuilding it instead would
  tie a dataset to the platform and scene code that made it: a scene built on a GPU
  differs from the CPU's in its last bits.

:func:`load_dataset` reads one back and checks it; :func:`dataset_scene` gives the
expert labeller the true scene (from ``scene.npz``, or rebuilt and checked for a
dataset made before it existed).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import logging
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from uavjax import config as config_lib
from uavjax.config import ConfigError, bounded
from uavjax.files import replacing_dir

FORMAT = "uavjax-hitl-dataset/1"
GROUPS_FILE = "groups.npz"
META_FILE = "meta.json"
#: The true scene the groups were flown in (every array of :class:`uavjax.scenes.Scene`),
#: so that the expert labeller needs no rebuild: a scene built on another platform (GPU
#: against CPU) or by later scene code differs in its last bits.
SCENE_FILE = "scene.npz"
EXIT_BAD_INPUT = 2
#: Arrays every dataset holds (``depth`` is optional).
REQUIRED = ("features", "positions", "headings", "velocities", "targets", "ranges",
            "trail", "box_center", "box_half", "box_valid", "cyl_center", "cyl_radius",
            "cyl_height", "cyl_valid", "episode", "step", "near")


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """How groups are collected (flags of ``python -m uavjax.collect``)."""

    groups: int = bounded(2000, 1, doc="groups to record")
    num_envs: int = bounded(64, 1, doc="UAVs flown together")
    noise: float = bounded(0.25, 0.0, 1.0, doc="uniform exploration noise on actions")
    stride: int = bounded(5, 1, doc="episode steps between the ends of two windows")
    near_fraction: float = bounded(0.5, 0.0, 1.0,
                                   doc="share of groups with an obstacle near")
    near_range: float = bounded(25.0, 0.0, lo_open=True,
                                doc="near: a horizontal reading below this (m)")
    chunk_steps: int = bounded(100, 1, doc="env steps per jitted chunk")
    max_env_steps: int = bounded(2_000_000, 1, doc="stop flying after this many")
    obstacle_radius: float = bounded(80.0, 1.0,
                                     doc="obstacles within this of the group (m)")
    max_boxes: int = bounded(48, 1, doc="nearby boxes kept per group")
    max_cylinders: int = bounded(64, 1, doc="nearby cylinders kept per group")
    trail: int = bounded(10, 0, doc="positions before the group, for context")
    depth: bool = bounded(True, doc="render the forward depth frames")
    seed: int = bounded(0, 0)


class Dataset(NamedTuple):
    """A loaded dataset: ``meta`` (``meta.json``), ``arrays`` (``groups.npz``), path."""

    path: Path
    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    @property
    def id(self) -> str:
        return self.meta["id"]

    @property
    def num_groups(self) -> int:
        return int(self.meta["groups"])


# --------------------------------------------------------------------------- the policy


def _quiet_absl():
    absl_log = logging.getLogger("absl")
    level = absl_log.level
    absl_log.setLevel(logging.ERROR)
    return absl_log, level


def load_run(run_dir: str | Path):
    """``(run_config, trainer, actor_params, meta)`` of a run's newest checkpoint.

    The actor is the run's selected policy (``best_policy.msgpack``, see
    ``train.select_every``) where there is one, else the checkpoint's.

    Only the agent is read from the checkpoint (restored as saved, then checked against
    the run's actor), so a change to the env's state does not stop a policy from flying.

    Raises:
      ConfigError: one line, for a missing run, config or checkpoint, or an actor that
        does not match the run's config.
    """
    import jax
    import orbax.checkpoint as ocp

    from uavjax.checkpoint import restore_target
    from uavjax.training import make_trainer, run_config_from_dict

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: no such run directory")
    path = run_dir / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"no config.yaml in {run_dir} (is it a training run directory?)")
    try:
        cfg = run_config_from_dict(config_lib.load_yaml(path))
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    ckpt_dir = (run_dir / "checkpoints").resolve()
    if not ckpt_dir.is_dir() or not any(ckpt_dir.iterdir()):
        raise ConfigError(f"no checkpoint in {ckpt_dir}")
    trainer = make_trainer(cfg, classifier_inputs=True)  # the env records them
    absl_log, level = _quiet_absl()
    manager = ocp.CheckpointManager(ckpt_dir, item_names=("state", "meta"))
    try:
        step = manager.latest_step()
        if step is None:
            raise ConfigError(f"no complete checkpoint in {ckpt_dir}")
        try:
            # The saved tree as its own target, on this process's device: a run
            # trained on a CPU is collected on a GPU (checkpoint.restore_target).
            saved = ocp.Checkpointer(ocp.StandardCheckpointHandler()).metadata(
                ckpt_dir / str(step) / "state").item_metadata.tree
            restored = manager.restore(step, args=ocp.args.Composite(
                state=ocp.args.StandardRestore(restore_target(saved)),
                meta=ocp.args.JsonRestore()))
            params = restored["state"]["agent"]["actor_params"]
        except Exception as e:  # orbax raises many kinds for a damaged checkpoint
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise ConfigError(f"cannot restore checkpoint {step} in {ckpt_dir}: "
                              f"{first}") from None
        meta = dict(restored["meta"])
    finally:
        manager.close()
        absl_log.setLevel(level)
    from uavjax.training import run_agent  # the run's agent, end to end or not

    agent = run_agent(cfg, trainer.env)
    like = jax.eval_shape(agent.init, jax.random.key(0)).actor_params
    got = jax.tree.map(lambda x: tuple(np.shape(x)), params)
    want = jax.tree.map(lambda x: tuple(x.shape), like)
    if jax.tree.structure(got) != jax.tree.structure(want) or got != want:
        raise ConfigError(f"checkpoint {step} in {ckpt_dir}: the actor's shapes do not "
                          "match the run's config.yaml")
    params = jax.tree.map(jax.numpy.asarray, params)
    meta["checkpoint_step"] = int(step)
    from uavjax.checkpoint import load_policy

    try:  # the policy training selected (train.select_every), as the evaluation flies
        selected = load_policy(run_dir, like)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    meta["policy_chunk"] = None
    if selected is not None:
        params, info = selected
        meta["policy_chunk"] = int(info["chunk"])
    return cfg, trainer, params, meta


# --------------------------------------------------------------------------- flying


def fly(env, act, actor_params, ccfg: CollectConfig, key, *, enough=None,
        log=None) -> dict[str, np.ndarray]:
    """Flies ``ccfg.num_envs`` UAVs in chunks until ``enough(records)`` or the budget.

    Returns per-step records ``[T, N, ...]`` (row 0 is the reset): ``features``,
    ``steps`` (the episode step, 0 right after a reset), ``episode`` (unique per env and
    episode), ``position``, ``heading``, ``velocity``, ``target``, ``ranges``.
    """
    import jax
    import jax.numpy as jnp

    from uavjax.wrappers import batch_env

    n = ccfg.num_envs
    benv = batch_env(env, n)
    ids = jnp.arange(n)

    def record(s, ep):
        return {"features": s.sim.history[:, -1], "steps": s.sim.steps,
                "episode": ep * n + ids, "position": s.info["position"],
                "heading": s.info["heading"], "velocity": s.info["velocity"],
                "target": s.info["target"], "ranges": s.info["ranges"]}

    @jax.jit
    def start(key):
        s = benv.reset(key)
        ep = jnp.zeros(n, jnp.int32)
        return s, ep, record(s, ep)

    @jax.jit
    def chunk(s, ep, key):
        def body(carry, k):
            s, ep = carry
            a = jax.vmap(act, (None, 0))(actor_params, s.obs)
            a = a + jax.random.uniform(k, a.shape, minval=-ccfg.noise, maxval=ccfg.noise)
            nxt = benv.step(s, jnp.clip(a, -1.0, 1.0))
            ep = ep + (nxt.done | nxt.truncated).astype(jnp.int32)
            return (nxt, ep), record(nxt, ep)

        (s, ep), rec = jax.lax.scan(body, (s, ep), jax.random.split(key, ccfg.chunk_steps))
        return s, ep, rec

    k_reset, k_fly = jax.random.split(key)
    s, ep, first = start(k_reset)
    parts = [jax.tree.map(lambda x: np.asarray(x)[None], first)]
    steps_done, t0 = 0, time.perf_counter()
    last_log = t0
    while True:
        k_fly, k = jax.random.split(k_fly)
        s, ep, rec = chunk(s, ep, k)
        parts.append(jax.tree.map(np.asarray, rec))
        steps_done += ccfg.chunk_steps * n
        records = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        stop = ((enough is not None and enough(records))
                or steps_done >= ccfg.max_env_steps)
        now = time.perf_counter()
        if log is not None and (stop or now - last_log > 10.0):
            log(f"collect: {steps_done} env steps flown in {now - t0:.0f} s")
            last_log = now
        if stop:
            return records


def candidate_windows(records: Mapping[str, np.ndarray], history: int, stride: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``(t [M], n [M])``: the rows ending a window of ``history`` steps of one episode.

    A window ends at row ``t`` of env ``n`` when the episode step there is at least
    ``history − 1``, ``(step − history + 1) % stride == 0``, and the ``history`` rows up
    to ``t`` are consecutive steps of the same episode.
    """
    steps, episode = records["steps"], records["episode"]
    h = history
    t_all, n_all = np.nonzero((steps >= h - 1) & ((steps - h + 1) % stride == 0))
    ok = t_all >= h - 1
    t_all, n_all = t_all[ok], n_all[ok]
    for k in range(1, h):
        same = ((episode[t_all - k, n_all] == episode[t_all, n_all])
                & (steps[t_all - k, n_all] == steps[t_all, n_all] - k))
        t_all, n_all = t_all[same], n_all[same]
    return t_all, n_all


def _is_near(records, t, n, near_range: float) -> np.ndarray:
    from uavjax.sensors import HORIZONTAL

    return records["ranges"][t, n][:, HORIZONTAL].min(axis=-1) < near_range


def select(records, ccfg: CollectConfig, history: int, rng: np.random.Generator
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t [G], n [G], near [G])`` of the chosen windows, in a random order.

    ``near_fraction`` of them near an obstacle where there are enough, the rest from the
    others; a stratum short of candidates is topped up from the other one.
    """
    t, n = candidate_windows(records, history, ccfg.stride)
    near = _is_near(records, t, n, ccfg.near_range)
    idx_near, idx_far = np.flatnonzero(near), np.flatnonzero(~near)
    want_near = min(round(ccfg.groups * ccfg.near_fraction), len(idx_near))
    want_far = min(ccfg.groups - want_near, len(idx_far))
    want_near = min(ccfg.groups - want_far, len(idx_near))
    pick = np.concatenate([rng.choice(idx_near, want_near, replace=False),
                           rng.choice(idx_far, want_far, replace=False)])
    pick = rng.permutation(pick)
    return t[pick], n[pick], near[pick]


def _enough(ccfg: CollectConfig, history: int):
    def check(records) -> bool:
        t, n = candidate_windows(records, history, ccfg.stride)
        near = _is_near(records, t, n, ccfg.near_range)
        want_near = round(ccfg.groups * ccfg.near_fraction)
        return (int(near.sum()) >= want_near
                and int((~near).sum()) >= ccfg.groups - want_near)

    return check


def scene_sha(scene) -> str:
    """SHA-256 (hex) of a scene's arrays: the expert labeller checks it is the same scene."""
    import jax

    h = hashlib.sha256()
    for leaf in jax.tree.leaves(scene):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def group_arrays(records, t, n, near, env, ccfg: CollectConfig, history: int,
                 key) -> dict[str, np.ndarray]:
    """The arrays of ``groups.npz`` for windows ending at rows ``(t, n)``."""
    import jax
    import jax.numpy as jnp

    from uavjax.scenes import nearby
    from uavjax.sensors import depth_raster

    window = t[:, None] + np.arange(-history + 1, 1)[None, :]  # [G, h]
    col = n[:, None]
    out: dict[str, np.ndarray] = {
        "features": records["features"][window, col].astype(np.float32),
        "positions": records["position"][window, col].astype(np.float32),
        "headings": records["heading"][window, col].astype(np.float32),
        "velocities": records["velocity"][window, col].astype(np.float32),
        "targets": records["target"][t, n].astype(np.float32),
        "ranges": records["ranges"][window, col].astype(np.float32),
        "episode": records["episode"][t, n].astype(np.int64),
        "step": records["steps"][t, n].astype(np.int32),
        "near": near.astype(bool),
    }
    k = ccfg.trail
    trail = np.full((len(t), k, 3), np.nan, np.float32)
    for j in range(k):  # j = 0 is the oldest
        back = history + k - 1 - j  # rows before the window's last row
        tt = t - back
        ok = tt >= 0
        ok[ok] &= ((records["episode"][tt[ok], n[ok]] == records["episode"][t[ok], n[ok]])
                   & (records["steps"][tt[ok], n[ok]]
                      == records["steps"][t[ok], n[ok]] - back))
        trail[ok, j] = records["position"][tt[ok], n[ok]]
    out["trail"] = trail

    scene, sc = env.scene, env.config.sensors
    centre = jnp.asarray(out["positions"].mean(axis=1))
    local = jax.jit(jax.vmap(lambda p: nearby(scene, p, ccfg.obstacle_radius,
                                              ccfg.max_boxes, ccfg.max_cylinders)[0])
                    )(centre)
    out.update({
        "box_center": np.asarray(local.box_center, np.float32),
        "box_half": np.asarray(local.box_half, np.float32),
        "box_valid": np.asarray(local.box_valid, bool),
        "cyl_center": np.asarray(local.cyl_center, np.float32),
        "cyl_radius": np.asarray(local.cyl_radius, np.float32),
        "cyl_height": np.asarray(local.cyl_height, np.float32),
        "cyl_valid": np.asarray(local.cyl_valid, bool),
    })
    if ccfg.depth:
        exact = dataclasses.replace(sc, range_noise_std=0.0, dropout_prob=0.0)
        render = jax.jit(jax.vmap(lambda p, h: depth_raster(scene, p, h, exact)))
        pos = out["positions"].reshape(-1, 3)
        head = out["headings"].reshape(-1, 3)
        frames = [np.asarray(render(pos[i:i + 512], head[i:i + 512]))
                  for i in range(0, len(pos), 512)]
        depth = np.concatenate(frames).reshape(len(t), history, sc.depth_height,
                                               sc.depth_width)
        out["depth"] = np.round(np.clip(depth, 0.0, 1.0) * 255).astype(np.uint8)
    del key
    return out


#: Name of the classifier's last input when ``avoidance.bearing_reading`` is on.
BEARING_FEATURE = "bearing_range"


def ends_with_bearing(names: Sequence[str] | None) -> bool:
    """Whether feature names (a dataset's or a classifier's) end with the range along the
    target's bearing; False without names (records older than it)."""
    return bool(names) and names[-1] == BEARING_FEATURE


def feature_names(env_cfg: Any, feature_size: int, bearing: bool) -> list[str]:
    """Names of the classifier feature vector's entries: the observation's (SPEC §4),
    e.g. ``d1 … d12``, ``heading_x``, then ``bearing_range`` if ``bearing``.
    ``feature_size``: the observation's features."""
    phi = ["heading_x", "heading_y", "heading_z", "vel_x", "vel_y", "vel_z"]
    zeta = ["distance_ratio", "yaw_error"] + (["dz_ratio"] if env_cfg.obs_target_height
                                              else [])
    tail = [BEARING_FEATURE] if bearing else []
    if env_cfg.obs == "depth":
        code = feature_size - 1 - len(phi) - len(zeta)
        return ["d1", *[f"c{i + 1}" for i in range(code)], *phi, *zeta, *tail]
    return [*[f"d{i + 1}" for i in range(12)], *phi, *zeta, *tail]


# --------------------------------------------------------------------------- files


def _file_sha(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def scene_arrays(scene) -> dict[str, np.ndarray]:
    """A scene's fields as NumPy arrays (the contents of ``scene.npz``)."""
    return {f.name: np.asarray(getattr(scene, f.name)) for f in dataclasses.fields(scene)}


def write_dataset(out: str | Path, arrays: Mapping[str, np.ndarray],
                  meta: Mapping[str, Any], *, scene: Mapping[str, np.ndarray] | None = None,
                  overwrite: bool = False) -> Path:
    """Writes ``groups.npz``, ``meta.json`` (with the dataset ``id``) and, given
    ``scene`` (:func:`scene_arrays`), ``scene.npz``, atomically.

    Raises:
      ConfigError: ``out`` exists and ``overwrite`` is False.
    """
    out = Path(out).expanduser().resolve()
    if out.exists() and not overwrite:
        raise ConfigError(f"--out: {out} already exists (pass --overwrite to replace it)")
    with replacing_dir(out) as tmp:
        np.savez_compressed(tmp / GROUPS_FILE, **arrays)
        sha = _file_sha(tmp / GROUPS_FILE)
        full = {"format": FORMAT, "id": sha[:16], "groups_sha256": sha, **meta}
        if scene is not None:
            np.savez_compressed(tmp / SCENE_FILE, **scene)
            full["scene_file_sha256"] = _file_sha(tmp / SCENE_FILE)
        (tmp / META_FILE).write_text(json.dumps(full, indent=2, sort_keys=True) + "\n")
    return out


def load_dataset(path: str | Path, *, verify: bool = True) -> Dataset:
    """Reads a dataset directory and checks it is whole and consistent.

    Args:
      path: the directory ``collect`` wrote.
      verify: check ``groups.npz`` against the SHA-256 in ``meta.json``.

    Raises:
      ConfigError: one line, for a missing, damaged or inconsistent dataset.
    """
    path = Path(path).expanduser()
    meta_path, npz_path = path / META_FILE, path / GROUPS_FILE
    if not path.is_dir():
        raise ConfigError(f"{path}: no such dataset directory")
    if not meta_path.is_file() or not npz_path.is_file():
        raise ConfigError(f"{path}: not a dataset (needs {META_FILE} and {GROUPS_FILE}; "
                          "make one with python -m uavjax.collect RUN_DIR)")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{meta_path}: cannot read it ({type(e).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ConfigError(f"{meta_path}: not a {FORMAT} record")
    if verify and _file_sha(npz_path) != meta.get("groups_sha256"):
        raise ConfigError(f"{npz_path}: does not match {META_FILE} (damaged or replaced)")
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile / numpy raise many kinds for a damaged file
        raise ConfigError(f"{npz_path}: cannot read it ({type(e).__name__})") from None
    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise ConfigError(f"{npz_path}: lacks {missing[0]!r}")
    g = int(meta.get("groups", -1))
    h, f = int(meta.get("history", -1)), int(meta.get("feature_size", -1))
    if arrays["features"].shape != (g, h, f):
        raise ConfigError(f"{npz_path}: features have shape {arrays['features'].shape}, "
                          f"{META_FILE} says ({g}, {h}, {f})")
    bad = [k for k in REQUIRED if arrays[k].shape[:1] != (g,)]
    if bad:
        raise ConfigError(f"{npz_path}: {bad[0]} has {arrays[bad[0]].shape[0]} groups, "
                          f"not {g}")
    return Dataset(path=path, meta=meta, arrays=arrays)


def dataset_run_config(meta: Mapping[str, Any]):
    """The source run's :class:`uavjax.training.RunConfig` recorded in ``meta.json``."""
    from uavjax.training import run_config_from_dict

    return run_config_from_dict(meta["run_config"])


def dataset_scene(ds: Dataset):
    """``(scene, env_cfg)``: the true scene the groups were flown in and the source
    run's env config.

    The scene is read from ``scene.npz`` and checked against both hashes in
    ``meta.json``. A dataset without it (written before it existed) has its scene
    rebuilt from the config, which must then match the recorded hash exactly.

    Raises:
      ConfigError: ``scene.npz`` is damaged, or the rebuilt scene differs.
    """
    import jax
    import jax.numpy as jnp

    from uavjax.scenes import Scene, make_scene_fn

    env_cfg = config_lib.from_dict(_env_config_type(), ds.meta["run_config"]["env"],
                                   prefix="env.")
    path = ds.path / SCENE_FILE
    if "scene_file_sha256" in ds.meta:
        if not path.is_file():
            raise ConfigError(f"{path}: missing ({META_FILE} records it)")
        if _file_sha(path) != ds.meta["scene_file_sha256"]:
            raise ConfigError(f"{path}: does not match {META_FILE} (damaged or replaced)")
        try:
            with np.load(path, allow_pickle=False) as z:
                scene = Scene(**{f.name: jnp.asarray(z[f.name])
                                 for f in dataclasses.fields(Scene)})
        except Exception as e:  # zipfile / numpy raise many kinds; a missing field too
            raise ConfigError(f"{path}: cannot read it ({type(e).__name__})") from None
        if scene_sha(scene) != ds.meta.get("scene_sha256"):
            raise ConfigError(f"{path}: not the scene {META_FILE} records")
        return scene, env_cfg
    scene = jax.jit(make_scene_fn(env_cfg.scene))(jax.random.key(0))
    if scene_sha(scene) != ds.meta.get("scene_sha256"):
        raise ConfigError(f"{ds.path}: the scene rebuilt from {META_FILE} differs from "
                          "the one the groups were flown in (the scene code or config "
                          "changed since collection, or it was collected on another "
                          f"platform; datasets with a {SCENE_FILE} do not need the "
                          "rebuild: collect again)")
    return scene, env_cfg


def _env_config_type():
    from uavjax.env import EnvConfig

    return EnvConfig


# --------------------------------------------------------------------------- collect


def collect(run_dir: str | Path, out: str | Path | None = None,
            ccfg: CollectConfig | None = None, *, overwrite: bool = False,
            log=None) -> Path:
    """Flies ``run_dir``'s policy and writes a dataset of ``ccfg.groups`` groups.

    Returns the dataset directory (default ``RUN_DIR/dataset``).

    Raises:
      ConfigError: bad input (see :func:`load_run`), a random-scene run (the expert needs
        one true scene), or an existing ``out`` without ``overwrite``.
    """
    import jax

    ccfg = ccfg or CollectConfig()
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "dataset"
    if out.exists() and not overwrite:
        raise ConfigError(f"--out: {out} already exists (pass --overwrite to replace it)")
    cfg, trainer, params, ckpt_meta = load_run(run_dir)
    env = trainer.env
    if cfg.env.random_scene:
        raise ConfigError(f"{run_dir}: env.random_scene runs are not supported (the "
                          "expert labeller needs the one true scene)")
    history = cfg.env.avoidance.history
    k_fly, k_groups = jax.random.split(jax.random.key(ccfg.seed))
    records = fly(env, trainer.act, params, ccfg, k_fly,
                  enough=_enough(ccfg, history), log=log)
    rng = np.random.default_rng(ccfg.seed)
    t, n, near = select(records, ccfg, history, rng)
    if len(t) < ccfg.groups:
        log(f"collect: note: only {len(t)} windows in {ccfg.max_env_steps} env steps; "
            f"writing {len(t)} groups, not {ccfg.groups}")
    if len(t) == 0:
        raise ConfigError("collect: no window of consecutive steps was flown (episodes "
                          "shorter than the history?)")
    arrays = group_arrays(records, t, n, near, env, ccfg, history, k_groups)
    meta = {
        "source_run": str(run_dir.resolve()),
        "checkpoint_step": ckpt_meta["checkpoint_step"],
        "policy_chunk": ckpt_meta["policy_chunk"],
        "episodes_trained": ckpt_meta.get("episodes"),
        "run_config": config_lib.to_dict(cfg),
        "scene": cfg.env.scene.name,
        "obs": cfg.env.obs,
        "algo": cfg.agent.algo,
        "scene_sha256": scene_sha(env.scene),
        "groups": len(t),
        "near_groups": int(near.sum()),
        "history": history,
        "feature_size": env.history_size,
        "feature_names": feature_names(cfg.env, env.feature_size,
                                       env.history_size > env.feature_size),
        "env_steps_flown": int(records["steps"].size - records["steps"].shape[1]),
        "collect": config_lib.to_dict(ccfg),
        "depth_max": cfg.env.sensors.depth_max,
        "range": cfg.env.sensors.range,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    path = write_dataset(out, arrays, meta, scene=scene_arrays(env.scene),
                         overwrite=overwrite)
    log(f"collect: {len(t)} groups ({int(near.sum())} near an obstacle) from "
        f"{meta['env_steps_flown']} env steps; wrote {path} "
        f"(id {json.loads((path / META_FILE).read_text())['id']})")
    return path


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block) and exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m uavjax.collect", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a trained baseline run")
    p.add_argument("--out", type=Path, help="dataset directory (default RUN_DIR/dataset)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    for f in dataclasses.fields(CollectConfig):
        flag = "--" + f.name.replace("_", "-")
        doc = f.metadata.get("doc", "") + f" (default {f.default})"
        if f.type in (bool, "bool"):
            p.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                           default=None, help=doc)
        else:
            kind = {"int": int, "float": float}.get(str(f.type), float)
            p.add_argument(flag, dest=f.name, type=kind, default=None, help=doc)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        fields = {f.name: getattr(args, f.name) for f in dataclasses.fields(CollectConfig)
                  if getattr(args, f.name) is not None}
        ccfg = config_lib.from_dict(CollectConfig, fields)
        collect(args.run_dir, args.out, ccfg, overwrite=args.overwrite)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
