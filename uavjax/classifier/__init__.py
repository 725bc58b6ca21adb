"""The avoidance classifier (SPEC §9): a Flax MLP from the last 5 feature vectors to
P(avoidance), its training on labelled groups, saving, loading and active labelling.

``python -m uavjax.classifier train DATASET LABELS`` (:mod:`uavjax.cli.classifier`) trains
it on the groups of a dataset (:mod:`uavjax.dataset`) and a label file
(:mod:`uavjax.label`), reports held-out accuracy, precision, recall, F1 and the
confusion matrix, and saves it; ``... eval CLASSIFIER DATASET LABELS`` scores a saved
one on labelled groups. A -H run uses it with
``python -m uavjax.train --avoidance classifier:PATH``: at every step the env feeds it the
last 5 feature vectors and sets the flag f where P(avoidance) > 0.5.

Model: the ``[5, F]`` features are flattened, standardised with the training rows' mean
and standard deviation (stored with the parameters), then ``hidden`` Dense + ReLU layers
and a Dense to one logit. Training: full-batch Adam on the class-weighted binary cross
entropy (each class carries half the weight, so a rare avoidance class is not ignored)
plus ``l2`` · Σ w² over the weights, ``steps`` steps in one jitted ``lax.scan``. (The L2
term matters: on a synthetic separable set of 320 groups × 100 features, held-out F1 is
0.98 with it and 0.80 without, and AdamW's decoupled decay of the same size did nothing;
on expert-labelled urban groups 1e-2 beat 1e-3 by 0.01–0.04 F1, see benchmarks/README.) Rows are sample-weighted, so the shapes (and
the compiled program) stay the same however many groups are labelled — what active
labelling, which retrains after every few labels, needs. Held-out groups are whole
*episodes* (a ``holdout`` share, drawn by ``seed``): groups of one flight look alike, so a
random split of groups would flatter the scores.

Saved classifiers are a directory: ``params/`` (orbax) and ``classifier.json`` (format,
config, history, feature size and names, the dataset id, held-out metrics).
:func:`load_classifier` returns a pure, jittable ``history [..., 5, F] -> P [...]``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp

from uavjax import config as config_lib
from uavjax.checkpoint import restore_target
from uavjax.config import ConfigError, bounded
from uavjax.files import read_record, replacing_dir

FORMAT = "uavjax-classifier/1"
META_FILE = "classifier.json"
PARAMS_DIR = "params"


@dataclasses.dataclass(frozen=True)
class ClassifierConfig:
    """The MLP and its training (flags of ``python -m uavjax.classifier train``)."""

    hidden: tuple[int, ...] = bounded((128, 64), 1, doc="hidden layer widths")
    learning_rate: float = bounded(3e-3, 0.0, lo_open=True, doc="Adam step size")
    l2: float = bounded(1e-2, 0.0, doc="L2 penalty on the weights, in the loss")
    steps: int = bounded(1500, 1, doc="full-batch gradient steps")
    holdout: float = bounded(0.2, 0.0, 0.9, doc="share of episodes held out")
    threshold: float = bounded(0.5, 0.0, 1.0, doc="P(avoidance) threshold")
    seed: int = bounded(0, 0)


class AvoidanceMLP(nn.Module):
    """``[..., history, F]`` standardised features → ``[...]`` logit of P(avoidance)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = x.reshape(*x.shape[:-2], -1)
        for i, width in enumerate(self.hidden):
            x = nn.relu(nn.Dense(width, name=f"hidden_{i}")(x))
        return nn.Dense(1, name="out")(x)[..., 0]


def _standardise(params: Mapping[str, Any], x: jax.Array) -> jax.Array:
    return (x - params["mean"]) / params["std"]


def make_predict(cfg: ClassifierConfig):
    """``predict(params, x [..., h, F]) -> P(avoidance) [...]``, pure and jittable."""
    model = AvoidanceMLP(cfg.hidden)

    def predict(params, x):
        return jax.nn.sigmoid(model.apply({"params": params["mlp"]},
                                          _standardise(params, x)))

    return predict


@functools.lru_cache(maxsize=16)
def make_fit(cfg: ClassifierConfig, shape: tuple[int, int]):
    """``fit(x [N, h, F], y [N], weight [N], key) -> (params, final loss)``, jitted (one
    per config and shape, cached: a second fit of the same sizes does not recompile).

    ``y`` is 0/1 (any value where ``weight`` is 0); ``weight`` is the per-row weight
    (0 leaves the row out). The standardisation is over the rows with weight > 0.
    """
    model = AvoidanceMLP(cfg.hidden)
    tx = optax.adam(cfg.learning_rate)

    @jax.jit
    def fit(x, y, weight, key):
        used = (weight > 0).astype(jnp.float32)
        n = jnp.maximum(used.sum(), 1.0)
        mean = jnp.einsum("n,nhf->hf", used, x) / n
        var = jnp.einsum("n,nhf->hf", used, jnp.square(x - mean)) / n
        std = jnp.maximum(jnp.sqrt(var), 1e-3)
        mlp = model.init(key, jnp.zeros((1, *shape)))["params"]
        xs = (x - mean) / std
        w = weight / jnp.maximum(weight.sum(), 1e-9)

        def loss_fn(mlp):
            logit = model.apply({"params": mlp}, xs)
            penalty = sum(jnp.sum(jnp.square(k)) for k in jax.tree.leaves(mlp))
            return (jnp.sum(w * optax.sigmoid_binary_cross_entropy(logit, y))
                    + cfg.l2 * penalty)

        def step(carry, _):
            mlp, opt = carry
            loss, grads = jax.value_and_grad(loss_fn)(mlp)
            updates, opt = tx.update(grads, opt, mlp)
            return (optax.apply_updates(mlp, updates), opt), loss

        (mlp, _), losses = jax.lax.scan(step, (mlp, tx.init(mlp)), None,
                                        length=cfg.steps)
        return {"mlp": mlp, "mean": mean, "std": std}, losses[-1]

    return fit


def class_weights(y: np.ndarray) -> np.ndarray:
    """``[N]`` row weights: each present class sums to ½ (0 where ``y < 0``)."""
    y = np.asarray(y)
    w = np.zeros(len(y), np.float32)
    for c in (0, 1):
        k = int((y == c).sum())
        if k:
            w[y == c] = 0.5 / k
    return w


def scores(y_true: np.ndarray, prob: np.ndarray, threshold: float = 0.5
           ) -> dict[str, Any]:
    """Accuracy, precision, recall, F1 and the confusion matrix of 0/1 labels.

    ``confusion`` is ``[[tn, fp], [fn, tp]]`` (rows: true normal, avoidance; columns:
    predicted). Precision, recall or F1 with a zero denominator are 0.
    """
    y = np.asarray(y_true).astype(bool)
    pred = np.asarray(prob) > threshold
    tp, fp = int((pred & y).sum()), int((pred & ~y).sum())
    fn, tn = int((~pred & y).sum()), int((~pred & ~y).sum())
    n = len(y)
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"n": n, "positives": int(y.sum()),
            "accuracy": (tp + tn) / n if n else 0.0, "precision": precision,
            "recall": recall, "f1": f1, "confusion": [[tn, fp], [fn, tp]]}


def confusion_text(m: Mapping[str, Any]) -> str:
    """The confusion matrix as a small table (rows true, columns predicted)."""
    (tn, fp), (fn, tp) = m["confusion"]
    w = max(9, len(str(max(tn, fp, fn, tp))) + 2)
    return "\n".join([
        "confusion matrix (rows: true label, columns: predicted)",
        f"{'':>12}{'normal':>{w}}{'avoidance':>{w + 2}}",
        f"{'normal':>12}{tn:>{w}}{fp:>{w + 2}}",
        f"{'avoidance':>12}{fn:>{w}}{tp:>{w + 2}}",
    ])


def heldout_episodes(episode: np.ndarray, holdout: float, seed: int) -> np.ndarray:
    """``[N]`` bool: rows of the episodes drawn (by ``seed``) to hold about ``holdout``
    of the rows out. Whole episodes go one way, never split."""
    episode = np.asarray(episode)
    if holdout <= 0:
        return np.zeros(len(episode), bool)
    uniq = np.random.default_rng(seed).permutation(np.unique(episode))
    counts = {e: int(c) for e, c in zip(*np.unique(episode, return_counts=True),
                                        strict=True)}
    out, total = set(), 0
    for e in uniq.tolist():
        if total >= holdout * len(episode):
            break
        out.add(e)
        total += counts[e]
    return np.isin(episode, list(out))


def train_classifier(features: np.ndarray, y: np.ndarray, episode: np.ndarray,
                     cfg: ClassifierConfig | None = None) -> tuple[Any, dict[str, Any]]:
    """Trains on the labelled rows (``y`` 0/1; −1 rows are left out) outside the held-out
    episodes; returns ``(params, report)`` with ``train`` and ``heldout`` scores.

    Raises:
      ConfigError: fewer than two labels of a class among the training rows.
    """
    cfg = cfg or ClassifierConfig()
    features = np.asarray(features, np.float32)
    y = np.asarray(y)
    held = heldout_episodes(episode, cfg.holdout, cfg.seed) & (y >= 0)
    train = (y >= 0) & ~held
    y_train = np.where(train, y, -1)
    for c, name in ((0, "normal"), (1, "avoidance")):
        if int((y_train == c).sum()) < 2:
            raise ConfigError(f"labels: {int((y_train == c).sum())} {name} groups to "
                              "train on; need at least 2 of each class")
    fit = make_fit(cfg, tuple(features.shape[1:]))
    params, loss = fit(jnp.asarray(features), jnp.asarray(np.maximum(y_train, 0),
                                                          jnp.float32),
                       jnp.asarray(class_weights(y_train)), jax.random.key(cfg.seed))
    predict = jax.jit(make_predict(cfg))
    prob = np.asarray(predict(params, jnp.asarray(features)))
    report = {"train": scores(y[train], prob[train], cfg.threshold),
              "final_loss": float(loss),
              "train_episodes": int(len(np.unique(np.asarray(episode)[train]))),
              "heldout_episodes": int(len(np.unique(np.asarray(episode)[held])))}
    if held.any():
        report["heldout"] = scores(y[held], prob[held], cfg.threshold)
    return params, report


class ActiveLearner:
    """Retrains the classifier on a growing label set over a fixed pool of groups.

    ``fit_predict(y [G])`` (−1 = not labelled) → ``P(avoidance) [G]`` for every group;
    the compiled fit is reused for every label count (weights, not shapes, change).
    """

    def __init__(self, features: np.ndarray, cfg: ClassifierConfig | None = None,
                 seed: int = 0):
        self.cfg = cfg or dataclasses.replace(ClassifierConfig(), steps=400)
        self.x = jnp.asarray(np.asarray(features, np.float32))
        self.fit = make_fit(self.cfg, tuple(features.shape[1:]))
        self.predict = jax.jit(make_predict(self.cfg))
        self.key = jax.random.key(seed)

    def fit_predict(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y)
        params, _ = self.fit(self.x, jnp.asarray(np.maximum(y, 0), jnp.float32),
                             jnp.asarray(class_weights(y)), self.key)
        return np.asarray(self.predict(params, self.x))


def uncertainty_order(prob: np.ndarray, labelled: np.ndarray) -> np.ndarray:
    """Unlabelled group indices, the least sure (|p − 0.5| smallest) first."""
    cand = np.flatnonzero(~np.asarray(labelled))
    return cand[np.argsort(np.abs(np.asarray(prob)[cand] - 0.5), kind="stable")]


# --------------------------------------------------------------------------- inputs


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
    # The observation's own bearing reading (obs_bearing_reading) ends its features.
    zeta += [BEARING_FEATURE] if getattr(env_cfg, "obs_bearing_reading", False) else []
    tail = [BEARING_FEATURE] if bearing else []
    if env_cfg.obs == "depth":
        code = feature_size - 1 - len(phi) - len(zeta)
        return ["d1", *[f"c{i + 1}" for i in range(code)], *phi, *zeta, *tail]
    return [*[f"d{i + 1}" for i in range(12)], *phi, *zeta, *tail]


# --------------------------------------------------------------------------- save/load


def save_classifier(path: str | Path, params: Any, cfg: ClassifierConfig,
                    meta: Mapping[str, Any], *, overwrite: bool = False) -> Path:
    """Saves a classifier directory atomically (temporary sibling, then a rename).

    ``meta`` must hold ``history`` and ``feature_size``.

    Raises:
      ConfigError: ``path`` exists and ``overwrite`` is False.
    """
    path = Path(path).expanduser().resolve()
    if path.exists() and not overwrite:
        raise ConfigError(f"--out: {path} already exists (pass --overwrite to replace it)")
    with replacing_dir(path) as tmp:
        ckptr = ocp.Checkpointer(ocp.StandardCheckpointHandler())
        ckptr.save(tmp / PARAMS_DIR, args=ocp.args.StandardSave(
            jax.tree.map(jnp.asarray, params)))
        ckptr.close()
        full = {"format": FORMAT, "config": config_lib.to_dict(cfg), **meta}
        (tmp / META_FILE).write_text(json.dumps(full, indent=2, sort_keys=True) + "\n")
    return path


def classifier_info(path: str | Path) -> dict[str, Any]:
    """The ``classifier.json`` record of a saved classifier.

    Raises:
      ConfigError: ``path`` is not a saved classifier.
    """
    path = Path(path).expanduser()
    meta_path = path / META_FILE
    if not meta_path.is_file():
        raise ConfigError(f"classifier: {path} is not a saved classifier (no "
                          f"{META_FILE}); train one with python -m uavjax.classifier "
                          "train DATASET LABELS")
    return read_record(meta_path, FORMAT, ("history", "feature_size", "config"),
                       "classifier")


class LoadedClassifier:
    """A saved classifier as a pure function ``history [..., h, F] -> P(avoidance) [...]``
    (the parameters are constants in it), with its ``history``, ``feature_size``,
    ``path`` and ``info`` (the record)."""

    def __init__(self, path: Path, params: Any, cfg: ClassifierConfig,
                 info: dict[str, Any]):
        self.path, self.params, self.cfg, self.info = path, params, cfg, info
        self.history = int(info["history"])
        self.feature_size = int(info["feature_size"])
        self._predict = make_predict(cfg)

    def __call__(self, history: jax.Array) -> jax.Array:
        if tuple(history.shape[-2:]) != (self.history, self.feature_size):
            raise ConfigError(
                f"classifier: {self.path} takes [{self.history}, {self.feature_size}] "
                f"features, got {list(history.shape[-2:])} (trained on another "
                "observation mode?)")
        return self._predict(self.params, history)

    def check_env(self, env: Any) -> None:
        """Raises ConfigError unless ``env`` keeps the history this classifier reads."""
        h, f = env.config.avoidance.history, env.history_size
        if (h, f) != (self.history, self.feature_size):
            raise ConfigError(
                f"avoidance: classifier {self.path} takes {self.history} feature vectors "
                f"of {self.feature_size} values, the env keeps {h} of {f} (collect the "
                "groups from a baseline with the same observation settings and "
                f"env.avoidance.bearing_reading={str(self.reads_bearing).lower()})")

    @property
    def reads_bearing(self) -> bool:
        """Whether the last input is the range along the target's bearing."""
        return reads_bearing(self.info)


def load_classifier(path: str | Path) -> LoadedClassifier:
    """Loads a saved classifier (see :class:`LoadedClassifier`).

    Raises:
      ConfigError: one line, for a missing or bad path or unreadable parameters.
    """
    path = Path(path).expanduser().resolve()
    info = classifier_info(path)
    try:
        cfg = config_lib.from_dict(ClassifierConfig, info["config"])
    except ConfigError as e:
        raise ConfigError(f"classifier: {path / META_FILE}: {e}") from None
    h, f = int(info["history"]), int(info["feature_size"])
    mlp = jax.eval_shape(AvoidanceMLP(cfg.hidden).init, jax.random.key(0),
                         jnp.zeros((1, h, f)))["params"]
    like = {"mlp": mlp, "mean": jax.ShapeDtypeStruct((h, f), jnp.float32),
            "std": jax.ShapeDtypeStruct((h, f), jnp.float32)}
    ckptr = ocp.Checkpointer(ocp.StandardCheckpointHandler())
    try:
        saved = ckptr.metadata(path / PARAMS_DIR).item_metadata.tree
        shapes = {jax.tree_util.keystr(k): tuple(v.shape) for k, v in
                  jax.tree_util.tree_flatten_with_path(saved)[0]}
        wanted = {jax.tree_util.keystr(k): tuple(v.shape) for k, v in
                  jax.tree_util.tree_flatten_with_path(like)[0]}
        if shapes != wanted:
            raise ConfigError(f"classifier: {path / PARAMS_DIR} does not match its "
                              f"record ({META_FILE})")
        tree = ckptr.restore(path / PARAMS_DIR,
                             args=ocp.args.StandardRestore(restore_target(like)))
    except ConfigError:
        raise
    except Exception as e:  # orbax raises many kinds; the user needs one line
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ConfigError(f"classifier: cannot restore {path / PARAMS_DIR}: {first}"
                          ) from None
    finally:
        ckptr.close()
    return LoadedClassifier(path, jax.tree.map(jnp.asarray, tree), cfg, info)


def parse_avoidance(spec: str) -> Path | None:
    """The path of ``classifier:PATH`` (checked to be a saved classifier); None for the
    other sources.

    Raises:
      ConfigError: ``classifier`` without a path, or a path that is not a classifier.
    """
    if not spec.startswith("classifier"):
        return None
    if not spec.startswith("classifier:") or not spec.split(":", 1)[1]:
        raise ConfigError("avoidance: 'classifier' needs a path: classifier:PATH (a "
                          "directory written by python -m uavjax.classifier train)")
    path = Path(spec.split(":", 1)[1]).expanduser().resolve()
    classifier_info(path)
    return path


def reads_bearing(info: Mapping[str, Any]) -> bool:
    """Whether a classifier record's inputs end with the range along the target's
    bearing (``avoidance.bearing_reading``); False for records without feature names."""
    return ends_with_bearing(info.get("feature_names"))


def classifier_for_run(run_cfg: Any) -> LoadedClassifier | None:
    """The classifier a run's ``avoidance: classifier:PATH`` names; None otherwise."""
    path = parse_avoidance(run_cfg.avoidance)
    return None if path is None else load_classifier(path)
