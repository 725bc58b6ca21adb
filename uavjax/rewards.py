"""Reward terms of the paper (eq. 3–9), each a pure function with its constants in config.

Sparse: arrival +σ, collision η, out of range η. Non-sparse per step: yaw penalty (eq. 3),
wander penalty (eq. 4–5), height penalty (eq. 6); in the avoidance state the yaw penalty is
replaced by the secondary-target reward r_sec (eq. 8–9).

In the avoidance state (issue 24, SPEC §6 "open to change on evidence"):
``sec_kind: paper`` (default) is eq. 8's step values μ₂ / μ₁ (fields, so a smaller μ is
a config); ``sec_kind: progress`` pays the horizontal distance gained towards the
secondary target this step, / ``sec_progress_scale`` — nothing for pointing at it or
hovering, at most v_max·Δt / scale a step (0.17 with the defaults, 30 m), so its total is
bounded by how long the state lasts (``avoidance.leave``, ``avoidance.max_steps``). When
the secondary target is renewed on a step, both distances are to the new one.
``sec_yaw_factor`` keeps that share of the yaw penalty in the state: 0, the paper's
eq. 9 (removed), is the default.

The default ``kind: paper`` is exactly these terms. ``kind: progress`` adds a
potential-based shaping term F = γ_s·Φ(s′) − Φ(s) with Φ = −distance / scale (Ng et al.,
1999); it exists because the paper's terms are all penalties but the arrival reward, so
an agent may learn that crashing early pays.

``progress_gamma`` (γ_s) defaults to 1, i.e. F = (d − d′) / scale, the distance gained.
With γ_s equal to the agent's γ = 0.98 the shaping is exactly policy-invariant in the
infinite-horizon limit, but each step also pays (1 − γ)·d / scale for merely being far
away; measured on an empty arena, TD3 then learned to fly away from the target
(ma-reward 170, 100 % out of range), while with γ_s = 1 it reached every target.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from uavjax.config import bounded

REWARD_KINDS = ("paper", "progress")
#: The secondary-target reward r_sec (``RewardConfig.sec_kind``).
SEC_KINDS = ("paper", "progress")


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Reward constants (SPEC §5, §6); defaults are the paper's."""

    kind: str = bounded("paper", choices=REWARD_KINDS, doc="paper | progress")
    arrival: float = bounded(8.0, doc="σ, arrival reward")
    collision: float = bounded(-12.0, doc="η, collision penalty")
    out_of_range: float = bounded(-12.0, doc="η, out-of-range penalty")
    yaw_threshold_deg: float = bounded(15.0, 0.0, 180.0, doc="ψ (deg)")
    yaw_coef: float = bounded(0.4, 0.0, doc="ξ")
    wander_coef: float = bounded(0.02, 0.0, doc="δ")
    wander_lambda: float = bounded(100.0, 0.0, lo_open=True, doc="λ (m)")
    height_beta1: float = bounded(10.0, 0.0, doc="β₁ (m)")
    height_beta2: float = bounded(20.0, 0.0, doc="β₂ (m)")
    height_alpha1: float = bounded(0.1, 0.0, doc="α₁")
    height_alpha2: float = bounded(0.2, 0.0, doc="α₂")
    sec_xi1_deg: float = bounded(10.0, 0.0, 180.0, doc="ξ₁ (deg) of r_sec")
    sec_xi2_deg: float = bounded(30.0, 0.0, 180.0, doc="ξ₂ (deg) of r_sec")
    sec_mu1: float = bounded(0.05, doc="μ₁ of r_sec")
    sec_mu2: float = bounded(0.15, doc="μ₂ of r_sec")
    progress_scale: float = bounded(10.0, 0.0, lo_open=True,
                                    doc="Φ = −distance / scale (m), kind progress")
    progress_gamma: float = bounded(1.0, 0.0, 1.0, doc="γ_s of the shaping term")
    sec_kind: str = bounded("paper", choices=SEC_KINDS,
                            doc="r_sec: paper (μ₂ / μ₁ a step) | progress (distance "
                            "gained towards the secondary target / sec_progress_scale)")
    sec_progress_scale: float = bounded(30.0, 0.0, lo_open=True,
                                        doc="sec_kind progress: metres gained per unit "
                                        "reward (m)")
    sec_yaw_factor: float = bounded(0.0, 0.0, 1.0,
                                    doc="share of the yaw penalty kept in the avoidance "
                                    "state (0: removed, the paper)")


def yaw_penalty(yaw_deg: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 3: 0 if |yaw| < ψ else −ξ·|yaw|/180. ``yaw_deg`` in degrees, any shape."""
    a = jnp.abs(yaw_deg)
    return jnp.where(a < cfg.yaw_threshold_deg, 0.0, -cfg.yaw_coef * a / 180.0)


def wander_penalty(distance: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 4–5: −δ·λ / max(d, λ), d the distance to the target (m)."""
    return -cfg.wander_coef * cfg.wander_lambda / jnp.maximum(distance, cfg.wander_lambda)


def height_penalty(dz: jax.Array, cfg: RewardConfig) -> jax.Array:
    """Eq. 6: 0 if |Δz| < β₁, −α₁ if < β₂, else −α₂; Δz the height difference (m)."""
    a = jnp.abs(dz)
    return jnp.where(a < cfg.height_beta1, 0.0,
                     jnp.where(a < cfg.height_beta2, -cfg.height_alpha1,
                               -cfg.height_alpha2))


def secondary_reward(s_yaw_deg: jax.Array, has_target: jax.Array,
                     cfg: RewardConfig) -> jax.Array:
    """Eq. 8: μ₂ if |s_yaw| < ξ₁, μ₁ if < ξ₂, else 0; 0 without a secondary target."""
    a = jnp.abs(s_yaw_deg)
    r = jnp.where(a < cfg.sec_xi1_deg, cfg.sec_mu2,
                  jnp.where(a < cfg.sec_xi2_deg, cfg.sec_mu1, 0.0))
    return jnp.where(has_target, r, 0.0)


def secondary_progress(dist_before: jax.Array, dist_after: jax.Array,
                       has_target: jax.Array, cfg: RewardConfig) -> jax.Array:
    """``sec_kind: progress``: (d − d′) / ``sec_progress_scale``, d and d′ the horizontal
    distances to the secondary target before and after the step (m); 0 without one."""
    return jnp.where(has_target, (dist_before - dist_after) / cfg.sec_progress_scale, 0.0)


def progress_term(dist_before: jax.Array, dist_after: jax.Array,
                  cfg: RewardConfig) -> jax.Array:
    """Potential-based shaping γ·Φ(s′) − Φ(s), Φ = −d / scale (0 unless kind=progress)."""
    phi0 = -dist_before / cfg.progress_scale
    phi1 = -dist_after / cfg.progress_scale
    shaped = cfg.progress_gamma * phi1 - phi0
    return shaped if cfg.kind == "progress" else jnp.zeros_like(shaped)


def step_reward(*, yaw_deg, distance, dz, s_yaw_deg, has_sec_target, avoiding,
                dist_before, arrived, collided, out_of_range, cfg: RewardConfig,
                sec_dist_before=None, sec_dist_after=None
                ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The total reward of one step and every term by name (``reward/<term>``).

    Normal state (eq. 7): r = r_wand + r_yaw + r_z. Avoidance state (eq. 9):
    r = r_sec + r_z + r_wand. Sparse terms are added on the step that ends the episode;
    a collision or out-of-range step gets no arrival reward.

    Args (all scalars ``[]`` for one UAV):
      yaw_deg: angle between heading and target bearing (deg).
      distance: distance to the target after the step (m).
      dz: height difference to the target (m).
      s_yaw_deg, has_sec_target: angle to the secondary target, and whether one exists.
      avoiding: the avoidance flag f (bool).
      dist_before: distance to the target before the step (for the progress term).
      arrived, collided, out_of_range: events of this step (bool).
      sec_dist_before, sec_dist_after: horizontal distances to the secondary target
        before and after the step (m); needed by ``sec_kind: progress`` only.

    ``sec_kind`` and ``sec_yaw_factor`` (module docstring) change the avoidance state's
    terms; at their defaults it is eq. 9.
    """
    failed = collided | out_of_range
    if cfg.sec_kind == "progress":
        if sec_dist_before is None or sec_dist_after is None:
            raise ValueError("step_reward: sec_kind 'progress' needs sec_dist_before "
                             "and sec_dist_after")
        sec = secondary_progress(sec_dist_before, sec_dist_after, has_sec_target, cfg)
    else:
        sec = secondary_reward(s_yaw_deg, has_sec_target, cfg)
    yaw = yaw_penalty(yaw_deg, cfg)
    # factor 0 gives +0.0 in the state, as the paper's removed term (never −0.0)
    kept = jnp.where(cfg.sec_yaw_factor > 0, cfg.sec_yaw_factor * yaw, 0.0)
    terms = {
        "yaw": jnp.where(avoiding, kept, yaw),
        "sec": jnp.where(avoiding, sec, 0.0),
        "wander": wander_penalty(distance, cfg),
        "height": height_penalty(dz, cfg),
        "progress": progress_term(dist_before, distance, cfg),
        "arrival": jnp.where(arrived & ~failed, cfg.arrival, 0.0),
        "collision": jnp.where(collided, cfg.collision, 0.0),
        "out_of_range": jnp.where(out_of_range & ~collided, cfg.out_of_range, 0.0),
    }
    terms = {k: jnp.asarray(v, jnp.float32) for k, v in terms.items()}
    total = sum(terms.values())
    return total, terms
