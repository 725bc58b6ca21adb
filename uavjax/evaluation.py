"""Evaluation (SPEC §10): fixed seeds, a deterministic policy, the paper's metrics.

* SR = successes / trials, with its 95 % Wilson interval (``sr_low``, ``sr_high``).
* Weighted ASS = (Σ_success steps_i / Σ_success D_i) · D̄_all: D_i the straight
  start–target distance, the sums over the successful trials, D̄_all the mean D over
  *all* trials of the evaluation set (the same fixed set for every model). It is the
  steps a model needs per metre on the trips it completes, scaled to the evaluation
  set's mean trip, so a model that succeeds only on short trips is not rewarded for
  their shortness. (With D̄ over the successful trials, as SPEC §10 once said, the
  formula reduces to their plain mean step count, kept as ``mean_steps_success``.)
* Mean steps, and collision / out-of-range / time-out rates.
* Across seeds (:func:`model_row`): each metric's mean, *sample* sd and 95 % t
  interval; two models compared by :func:`compare_rows` (paired by seed), with the
  verdict of :mod:`uavjax.stats`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavjax import stats
from uavjax.env import Env
from uavjax.multi import MultiEnv, make_multi_rollout
from uavjax.wrappers import batch_env

OUTCOMES = ("success", "collision", "out_of_range", "timeout")


def make_rollout(env: Env, act, trials: int = 100):
    """A jitted ``run(actor_params, key)`` that flies ``trials`` episodes in parallel.

    Compiled once per ``(env, act, trials)`` and reused for any parameters and key (the
    training loop validates with it every few chunks). Returns device arrays
    ``(positions [T+1, trials, 3], outcome [trials], steps, distance, target,
    episode_return)``; :func:`rollout` documents them.
    """
    if isinstance(env, MultiEnv):  # several UAVs per world: per-UAV trials
        return make_multi_rollout(env, act, trials)
    benv = batch_env(env, trials, auto_reset=False)
    steps = env.config.max_steps

    @jax.jit
    def run(actor_params, key):
        s0 = benv.reset(key)

        def body(carry):
            t, state, alive, outcome, n, ret, pos = carry
            action = jax.vmap(act, (None, 0))(actor_params, state.obs)
            nxt = benv.step(state, action)
            m = nxt.metrics
            code = jnp.select([m["arrived"] > 0, m["collided"] > 0, m["out_of_range"] > 0,
                               nxt.truncated], [0, 1, 2, 3], -1)
            ends = alive & (nxt.done | nxt.truncated)
            outcome = jnp.where(ends, code, outcome)
            n = n + alive
            ret = ret + jnp.where(alive, nxt.reward, 0.0)
            pos = pos.at[t].set(jnp.where(alive[:, None], nxt.info["position"],
                                          state.info["position"]))
            # Frozen envs keep their last state so their positions stay put.
            state = jax.tree.map(
                lambda a, b: jnp.where(alive.reshape(alive.shape + (1,) * (a.ndim - 1)),
                                       a, b), nxt, state)
            return t + 1, state, alive & ~ends, outcome, n, ret, pos

        def running(carry):
            return (carry[0] < steps) & jnp.any(carry[2])

        p0 = s0.info["position"]
        init = (jnp.zeros((), jnp.int32), s0, jnp.ones(trials, bool), jnp.full(trials, 3),
                jnp.zeros(trials, jnp.int32), jnp.zeros(trials),
                jnp.zeros((steps,) + p0.shape, p0.dtype))
        # Stops once every trial has ended: the steps after it would change nothing
        # but the positions' rows, each trial frozen where it ended.
        t, state, _, outcome, n, ret, pos = jax.lax.while_loop(running, body, init)
        after = jnp.arange(steps)[:, None, None] >= t
        pos = jnp.where(after, state.info["position"][None], pos)
        pos = jnp.concatenate([p0[None], pos])
        return pos, outcome, n, s0.info["init_distance"], s0.info["target"], ret

    return run


def rollout(env: Env, act, actor_params, trials: int = 100, seed: int = 12345, *,
            run=None) -> dict[str, np.ndarray]:
    """Runs ``trials`` episodes in parallel (no auto-reset) with ``act(params, obs)``.

    Returns NumPy arrays: ``positions [T+1, trials, 3]`` (frozen after each episode ends),
    ``outcome [trials]`` (index into OUTCOMES), ``steps [trials]``, ``distance [trials]``
    (start–target), ``target [trials, 3]``, ``episode_return [trials]``. ``run``: a
    :func:`make_rollout` of the same env, policy and trials, to skip compiling again.
    """
    run = make_rollout(env, act, trials) if run is None else run
    out = jax.device_get(run(actor_params, jax.random.key(seed)))
    pos, outcome, n, dist, target, ret = out[:6]
    roll = {"positions": np.asarray(pos), "outcome": np.asarray(outcome),
            "steps": np.asarray(n), "distance": np.asarray(dist),
            "target": np.asarray(target), "episode_return": np.asarray(ret)}
    if len(out) > 6:  # several UAVs per world (uavjax.multi.make_multi_rollout)
        roll["uav_collision"] = np.asarray(out[6])
    return roll


def outcome_codes(outcome: Sequence[Any] | np.ndarray) -> np.ndarray:
    """``[trials]`` outcome indices into OUTCOMES from indices or names (``"success"``)."""
    arr = np.asarray(outcome)
    if arr.dtype.kind in "US":
        try:
            return np.array([OUTCOMES.index(str(o)) for o in arr], dtype=np.int64)
        except ValueError as e:
            raise ValueError(f"outcome names must be among {OUTCOMES}: {e}") from None
    codes = arr.astype(np.int64)
    if codes.size and (codes.min() < 0 or codes.max() >= len(OUTCOMES)):
        raise ValueError(f"outcome indices must lie in [0, {len(OUTCOMES)}), got "
                         f"{sorted(set(codes.tolist()))}")
    return codes


def weighted_ass(outcome: np.ndarray, steps: np.ndarray, distance: np.ndarray,
                 mean_distance: float | None = None) -> float | None:
    """Weighted ASS (SPEC §10): ``(Σ_ok steps / Σ_ok D) · D̄_all``; None without success.

    Args:
      outcome: ``[trials]`` indices into OUTCOMES (0 = success).
      steps: ``[trials]`` steps flown.
      distance: ``[trials]`` straight start–target distances D (m).
      mean_distance: D̄_all, the mean D of the whole evaluation set; by default the
        mean of ``distance``, which is that when the arrays hold every trial of it.
    """
    outcome, steps, distance = (np.asarray(outcome), np.asarray(steps, np.float64),
                                np.asarray(distance, np.float64))
    ok = outcome == 0
    if not ok.any():
        return None
    d_all = float(distance.mean()) if mean_distance is None else float(mean_distance)
    return float(steps[ok].sum() / distance[ok].sum() * d_all)


def summarize(outcome: np.ndarray, steps: np.ndarray, distance: np.ndarray,
              mean_distance: float | None = None) -> dict[str, Any]:
    """The paper's metrics from per-trial outcomes (indices into OUTCOMES).

    Args:
      outcome, steps, distance: ``[trials]`` each, every trial of the evaluation set.
      mean_distance: D̄_all of :func:`weighted_ass` (default: the mean of ``distance``).

    Returns:
      ``trials``, ``successes``, ``sr`` with its 95 % Wilson bounds ``sr_low`` /
      ``sr_high``, the three failure rates, ``mean_steps``, ``mean_distance``
      (D̄_all), ``weighted_ass`` and ``mean_steps_success`` (None without a success).
    """
    outcome = outcome_codes(outcome)
    steps, distance = np.asarray(steps), np.asarray(distance)
    trials = len(outcome)
    ok = outcome == 0
    sr = stats.wilson(int(ok.sum()), trials)
    out: dict[str, Any] = {"trials": trials, "successes": int(ok.sum()),
                           "sr": float(ok.mean()), "sr_low": sr.low,
                           "sr_high": sr.high}
    for i, name in enumerate(OUTCOMES[1:], start=1):
        out[f"{name}_rate"] = float((outcome == i).mean())
    out["mean_steps"] = float(steps.mean())
    out["mean_distance"] = (float(distance.mean()) if mean_distance is None
                            else float(mean_distance))
    out["weighted_ass"] = weighted_ass(outcome, steps, distance, out["mean_distance"])
    out["mean_steps_success"] = float(steps[ok].mean()) if ok.any() else None
    return out


def summarize_records(records: Mapping[str, Any],
                      mean_distance: float | None = None) -> dict[str, Any]:
    """:func:`summarize` of per-trial records ``{"outcome", "steps", "distance"}``.

    ``records`` maps each name to ``[trials]`` values (outcomes as indices or names),
    e.g. the columns of an evaluation's per-trial file; other keys are ignored.
    """
    missing = [k for k in ("outcome", "steps", "distance") if k not in records]
    if missing:
        raise ValueError(f"per-trial records lack {missing}")
    return summarize(records["outcome"], records["steps"], records["distance"],
                     mean_distance)


def evaluation_set_distance(record_sets: Iterable[Mapping[str, Any]],
                            rtol: float = 1e-5) -> float:
    """D̄_all of record sets flown on one evaluation set; ValueError if they differ.

    Every model and seed of a table must fly the same starts and targets (SPEC §10);
    this checks that their distances agree trial by trial and returns their mean.
    """
    ref = None
    for records in record_sets:
        d = np.asarray(records["distance"], np.float64)
        if ref is None:
            ref = d
        elif d.shape != ref.shape or not np.allclose(d, ref, rtol=rtol, atol=1e-3):
            raise ValueError("the record sets were not flown on the same evaluation "
                             "set: their start-target distances differ")
    if ref is None:
        raise ValueError("no record sets")
    return float(ref.mean())


def seed_summary(metrics: Mapping[str, Any], records: Mapping[str, Any] | None = None,
                 mean_distance: float | None = None) -> dict[str, Any]:
    """One seed's summary for :func:`model_row`, from what an evaluation left behind.

    Args:
      metrics: the evaluation's stored metrics (``eval.json``, ``evaluation.json`` or
        a study's per-seed entry): ``trials``, ``sr`` and the rates.
      records: its per-trial records, if kept; then every metric is recomputed from
        them (:func:`summarize_records`), ``mean_distance`` as there.
      mean_distance: D̄_all for the recomputation.

    Returns:
      A :func:`summarize`-like dict (``successes`` from ``sr · trials``, the SR's Wilson
      bounds) with ``source``: ``"records"`` (recomputed),
      ``"evaluation"`` (stored since the weighted-ASS fix: it carries
      ``mean_distance``) or ``"legacy"`` (stored before it: the stored "weighted ASS"
      was the plain mean step count of the successes, so it is returned as
      ``mean_steps_success`` and ``weighted_ass`` is None — not recoverable without
      the trials' distances).
    """
    if records is not None:
        return {**summarize_records(records, mean_distance), "source": "records"}
    trials = int(metrics["trials"])
    successes = int(round(float(metrics["sr"]) * trials))
    w = stats.wilson(successes, trials)
    out = {k: metrics.get(k) for k in ROW_METRICS}
    out.update(trials=trials, successes=successes, sr=w.estimate, sr_low=w.low,
               sr_high=w.high)
    if "mean_distance" in metrics:
        out["source"] = "evaluation"
    else:
        out["weighted_ass"] = None
        out["mean_steps_success"] = metrics.get("mean_steps_success",
                                                metrics.get("weighted_ass"))
        out["source"] = "legacy"
    return out


#: Metrics :func:`model_row` aggregates across seeds, and whether higher is better.
ROW_METRICS = {"sr": True, "weighted_ass": False, "mean_steps_success": False,
               "mean_steps": False, "collision_rate": False, "out_of_range_rate": False,
               "timeout_rate": False}


def _summary_dict(s: stats.MeanSummary) -> dict[str, Any]:
    return {"n": s.n, "mean": s.mean, "sd": s.sd, "low": s.interval.low,
            "high": s.interval.high, "confidence": s.interval.confidence,
            "method": s.interval.method}


def model_row(per_seed: Mapping[Any, Mapping[str, Any]], confidence: float = 0.95,
              method: str = "t") -> dict[str, Any]:
    """One model's table row across seeds, from each seed's :func:`summarize` output.

    Args:
      per_seed: ``{seed: summary}``; a summary needs ``successes`` and ``trials``
        and may hold any metric of ROW_METRICS (None where undefined, e.g. weighted
        ASS without a success).
      confidence: of every interval (0.95).
      method: across seeds, ``"t"`` or ``"bootstrap"`` (:func:`stats.mean_interval`).

    Returns:
      ``seeds`` (sorted as strings), ``per_seed`` ``{seed: {sr, sr_low, sr_high
      (Wilson), successes, trials, and the seed's metrics}}``, and per metric of
      ROW_METRICS present ``{n, mean, sd (sample, n − 1), low, high, confidence,
      method}`` over the seeds where it is defined.
    """
    if not per_seed:
        raise ValueError("model_row needs at least one seed")
    seeds = sorted(per_seed, key=str)
    row: dict[str, Any] = {"seeds": [str(s) for s in seeds], "per_seed": {}}
    for seed in seeds:
        s = per_seed[seed]
        w = stats.wilson(int(s["successes"]), int(s["trials"]), confidence)
        row["per_seed"][str(seed)] = {**{k: s.get(k) for k in ROW_METRICS if k in s},
                                      "successes": int(s["successes"]),
                                      "trials": int(s["trials"]), "sr": w.estimate,
                                      "sr_low": w.low, "sr_high": w.high}
    for metric in ROW_METRICS:
        vals = [row["per_seed"][str(s)].get(metric) for s in seeds]
        vals = [v for v in vals if v is not None]
        if vals:
            row[metric] = _summary_dict(stats.mean_interval(vals, confidence, method))
    return row


def compare_rows(row_a: Mapping[str, Any], row_b: Mapping[str, Any],
                 metric: str = "sr", *, confidence: float = 0.95, method: str = "t",
                 min_seeds: int = stats.MIN_SEEDS) -> stats.Comparison:
    """Model a against model b on ``metric`` across seeds (rows of :func:`model_row`).

    Paired by seed when both rows have the same seeds (then only the seeds where the
    metric is defined in both count), else unpaired (Welch). Higher is better for SR,
    lower for the rest (ROW_METRICS).
    """
    if metric not in ROW_METRICS:
        raise ValueError(f"metric must be one of {list(ROW_METRICS)}, got {metric!r}")
    pa, pb = row_a["per_seed"], row_b["per_seed"]
    if set(pa) == set(pb):
        shared = [s for s in row_a["seeds"]
                  if pa[s].get(metric) is not None and pb[s].get(metric) is not None]
        a = [pa[s][metric] for s in shared]
        b = [pb[s][metric] for s in shared]
        paired = True
    else:
        a = [v[metric] for v in pa.values() if v.get(metric) is not None]
        b = [v[metric] for v in pb.values() if v.get(metric) is not None]
        paired = False
    if not a or not b:
        raise ValueError(f"no seed defines {metric} in both rows")
    return stats.compare(a, b, paired=paired, higher_is_better=ROW_METRICS[metric],
                         confidence=confidence, method=method, min_seeds=min_seeds)


def evaluate_policy(env: Env, act, actor_params, trials: int = 100,
                    seed: int = 12345, *, run=None
                    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Rollout + summary: ``(metrics, rollout arrays)`` (``run``: as :func:`rollout`)."""
    roll = rollout(env, act, actor_params, trials, seed, run=run)
    metrics = summarize(roll["outcome"], roll["steps"], roll["distance"])
    metrics["mean_return"] = float(roll["episode_return"].mean())
    if "uav_collision" in roll:  # the share of trials ended by hitting another UAV
        metrics["uav_collision_rate"] = float(roll["uav_collision"].mean())
    return metrics, roll
