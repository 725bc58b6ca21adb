"""Analytic ray casting against a :class:`~uavjax.scenes.Scene`: boxes, cylinders, ground.

Pure, jittable and vmappable; static shapes; float32; never NaN for finite inputs.

Obstacles are closed sets: axis-aligned boxes, vertical cylinders standing on z = 0 (side,
top cap and bottom cap — the latter lies on the ground) and the half-space z ≤ 0 below the
ground plane. A ray ``origin + t · dir`` (t ≥ 0) returns the smallest t at which it meets
any of them, clipped to ``max_range``; an origin inside an obstacle or on / below the
ground returns 0. Invalid (padding) rows are never hit.

Each obstacle is intersected as the intersection of per-axis intervals of t (the slab test;
for a cylinder the infinite-cylinder interval and the z slab), so hits on faces, edges and
caps need no special cases. Division by a zero direction component never happens: a
component whose magnitude is below ``_TINY`` is replaced by ``_TINY``, which moves the ray
by less than 1e-17 m over any range used here, so rays parallel to a face or an axis give
the exact answer with no 0/0.

Cost: with ``broad_phase=True`` (default) each origin first keeps its ``max_boxes`` /
``max_cylinders`` nearest obstacles within ``max_range`` (:func:`uavjax.scenes.nearby`,
O(Kb + Kc) per origin), and its R rays are tested against those only — O(R·M) instead of
O(R·K). ``overflow`` (see :func:`cast_rays_with_overflow`) reports when more obstacles lay
within range than the capacity held, i.e. when the answer may differ from brute force.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavjax import scenes as scenes_lib
from uavjax.scenes import Scene

#: Direction components smaller than this in magnitude are treated as this (no 0/0).
_TINY = 1e-20
#: Obstacles per ``lax.scan`` step in the brute-force path (``broad_phase=False``).
BRUTE_FORCE_CHUNK = 64


def _safe_dirs(dirs: jax.Array) -> jax.Array:
    """Replaces components with ``|d| < _TINY`` by ``_TINY``, so ``1 / d`` is finite."""
    return jnp.where(jnp.abs(dirs) < _TINY, _TINY, dirs)


# Select-based min / max: XLA's NaN-propagating minimum / maximum do not vectorise as well
# on CPU, and no operand here can be NaN.
def _min(a, b):
    return jnp.where(a < b, a, b)


def _max(a, b):
    return jnp.where(a > b, a, b)


def _ray_boxes(origin, dirs, inv, t_max, center, half, valid):
    """Distance of each ray to its nearest box, or ``t_max`` for none: ``[R]``.

    Args:
      origin: ``[3]``; dirs, inv: ``[R, 3]`` safe directions and their inverses;
      t_max: ``[R]`` only hits closer than this count; center, half: ``[M, 3]``;
      valid: ``[M]``.
    """
    del dirs
    rel = center - origin  # relative first: small, nearly exact differences in float32
    # Per-axis slab intervals in t, intersected with [0, t_max] (a rays x boxes layout
    # with one array per axis: far faster on CPU than a trailing axis of size 3).
    t_near = jnp.zeros((inv.shape[0], rel.shape[0]), inv.dtype)
    t_far = jnp.where(valid[None], t_max[:, None], -1.0)
    for k in range(3):
        a = (rel[None, :, k] - half[None, :, k]) * inv[:, k:k + 1]
        b = (rel[None, :, k] + half[None, :, k]) * inv[:, k:k + 1]
        t_near = _max(t_near, _min(a, b))
        t_far = _min(t_far, _max(a, b))
    return jnp.min(jnp.where(t_near <= t_far, t_near, t_max[:, None]), axis=-1)


def _ray_cylinders(origin, dirs, inv, t_max, center, radius, height, valid):
    """Distance of each ray to its nearest vertical cylinder, or ``t_max``: ``[R]``.

    Args:
      origin: ``[3]``; dirs, inv: ``[R, 3]``; t_max: ``[R]``; center: ``[M, 2]``;
      radius, height, valid: ``[M]``.
    """
    rx = origin[0] - center[None, :, 0]  # [1, M] origin relative to the axis
    ry = origin[1] - center[None, :, 1]
    dx, dy = dirs[:, 0:1], dirs[:, 1:2]  # [R, 1]
    a = dx * dx + dy * dy  # squared horizontal speed
    # A (near-)vertical ray never enters through the side: it is inside the infinite
    # cylinder for all t or never. Below this threshold a side hit would lie beyond
    # r / sqrt(a) > 1e5 m, out of any range.
    vertical = a < 1e-12
    a_safe = jnp.where(vertical, 1.0, a)
    inv_sqrt_a = jax.lax.rsqrt(a_safe)
    # Closest approach of the horizontal projection to the axis: parameter and distance.
    t_mid = -(rx * dx + ry * dy) / a_safe  # [R, M]
    perp = jnp.abs(rx * dy - ry * dx) * inv_sqrt_a
    r = radius[None]
    # (r − p)(r + p) rather than r² − p²: accurate half chord near tangency.
    disc = (r - perp) * (r + perp)
    half_chord = jnp.sqrt(_max(disc, 0.0)) * inv_sqrt_a
    inside_inf = rx * rx + ry * ry <= r * r  # [1, M]
    side_ok = jnp.where(vertical, inside_inf, disc >= 0.0)
    t0 = jnp.where(vertical, -jnp.inf, t_mid - half_chord)
    t1 = jnp.where(vertical, jnp.inf, t_mid + half_chord)
    # z slab [0, height].
    iz = inv[:, 2:3]
    z_a = -origin[2] * iz
    z_b = (height[None] - origin[2]) * iz
    t_near = _max(_max(t0, _min(z_a, z_b)), 0.0)
    t_far = _min(_min(t1, _max(z_a, z_b)), t_max[:, None])
    hit = valid[None] & side_ok & (t_near <= t_far)
    return jnp.min(jnp.where(hit, t_near, t_max[:, None]), axis=-1)


def _ray_ground(origin, dirs, t_max):
    """Distance to the ground half-space z ≤ 0 (0 on or below it), or ``t_max``: ``[R]``."""
    dz = dirs[:, 2]
    down = dz < 0.0
    t = origin[2] / jnp.where(down, -dz, 1.0)
    t = jnp.where(down, _min(t, t_max), t_max)
    return jnp.where(origin[2] <= 0.0, 0.0, t)


def _scan_min(fn, n_per_chunk, arrays, pad_values, init):
    """Min over obstacle chunks with ``lax.scan``: ``fn(best [R], *chunk) -> [R]``.

    ``arrays`` share the leading obstacle dim K; they are padded (with ``pad_values``) to
    a multiple of ``n_per_chunk`` so that every chunk has the same static shape.
    """
    k = arrays[0].shape[0]
    if k <= n_per_chunk:
        return fn(init, *arrays)
    n_chunks = -(-k // n_per_chunk)
    pad = n_chunks * n_per_chunk - k
    chunked = []
    for x, v in zip(arrays, pad_values, strict=True):
        if pad:
            x = jnp.concatenate([x, jnp.full((pad, *x.shape[1:]), v, x.dtype)])
        chunked.append(x.reshape(n_chunks, n_per_chunk, *x.shape[1:]))

    def body(best, chunk):
        return fn(best, *chunk), None

    best, _ = jax.lax.scan(body, init, tuple(chunked))
    return best


def _cast_single(scene: Scene, origin: jax.Array, dirs: jax.Array, max_range,
                 broad_phase: bool, max_boxes: int, max_cylinders: int,
                 chunk: int | None):
    """Single-origin core: ``origin [3]``, ``dirs [R, 3]`` → (``[R]``, overflow ``[]``).
    """
    origin = jnp.asarray(origin, jnp.float32)
    dirs = _safe_dirs(jnp.asarray(dirs, jnp.float32))
    inv = 1.0 / dirs
    max_range = jnp.asarray(max_range, jnp.float32)
    if broad_phase:
        scene, overflow = scenes_lib.nearby(scene, origin, max_range, max_boxes,
                                            max_cylinders)
    else:
        overflow = jnp.zeros((), bool)
    t = _ray_ground(origin, dirs, jnp.broadcast_to(max_range, dirs.shape[:1]))

    def boxes(best, c, h, v):
        return _ray_boxes(origin, dirs, inv, best, c, h, v)

    def cylinders(best, c, r, h, v):
        return _ray_cylinders(origin, dirs, inv, best, c, r, h, v)

    box_args = (scene.box_center, scene.box_half, scene.box_valid)
    cyl_args = (scene.cyl_center, scene.cyl_radius, scene.cyl_height, scene.cyl_valid)
    if chunk is None:
        t = cylinders(boxes(t, *box_args), *cyl_args)
    else:
        t = _scan_min(boxes, chunk, box_args, (0.0, 0.0, False), t)
        t = _scan_min(cylinders, chunk, cyl_args, (0.0, 0.0, 0.0, False), t)
    return t, overflow


def _vmap_leading(fn, origins: jax.Array, dirs: jax.Array):
    """Maps ``fn(origin [3], dirs [R, 3]) -> ([R], [])`` over the broadcast leading dims.

    The one place that batches the single-origin core. An argument is mapped only along
    the leading dims it really has (size > 1); along the others it is passed unmapped, so
    e.g. one origin with many direction sets runs its broad phase once, and shared
    directions are never copied per origin.
    """
    batch = jnp.broadcast_shapes(origins.shape[:-1], dirs.shape[:-2])
    n = len(batch)
    o = origins.reshape((1,) * (n - origins.ndim + 1) + origins.shape)
    d = dirs.reshape((1,) * (n - dirs.ndim + 2) + dirs.shape)
    mapped = [i for i in range(n) if batch[i] != 1]
    map_o = [i for i in mapped if o.shape[i] != 1]
    map_d = [i for i in mapped if d.shape[i] != 1]
    o = o.reshape(tuple(o.shape[i] for i in map_o) + (3,))
    d = d.reshape(tuple(d.shape[i] for i in map_d) + d.shape[n:])
    f = fn
    for i in reversed(mapped):
        f = jax.vmap(f, in_axes=(0 if i in map_o else None, 0 if i in map_d else None))
    dist, overflow = f(o, d)
    return dist.reshape(batch + dist.shape[-1:]), overflow.reshape(batch)


def cast_rays_with_overflow(scene: Scene, origins: jax.Array, dirs: jax.Array,
                            max_range: float | jax.Array, *, broad_phase: bool = True,
                            max_boxes: int = 16, max_cylinders: int = 16,
                            brute_force_chunk: int | None = BRUTE_FORCE_CHUNK):
    """Ray distances and the broad-phase overflow flag.

    Args:
      scene: one (unbatched) scene; ``vmap`` this function for a batch of scenes.
      origins: ``[..., 3]`` ray origins (m).
      dirs: ``[..., R, 3]`` unit directions; the leading dims broadcast with those of
        ``origins`` (e.g. origins ``[N, 3]`` with dirs ``[R, 3]`` or ``[N, R, 3]``).
      max_range: ``[]`` range (m); readings are clipped to it, and the broad phase keeps
        obstacles within it.
      broad_phase: keep only the nearest obstacles per origin (see module doc); False is
        brute force over every obstacle.
      max_boxes, max_cylinders: broad-phase capacities (static).
      brute_force_chunk: with ``broad_phase=False``, obstacles per ``lax.scan`` step
        (None: one broadcast over all obstacles).

    Returns:
      ``(dist [..., R], overflow [...])``: distances in [0, max_range] (0 inside an
      obstacle or below ground), and whether the broad phase of that origin dropped an
      obstacle within range (always False with ``broad_phase=False``).
    """
    origins = jnp.asarray(origins, jnp.float32)
    dirs = jnp.asarray(dirs, jnp.float32)
    if origins.shape[-1:] != (3,) or dirs.ndim < 2 or dirs.shape[-1] != 3:
        raise ValueError(f"cast_rays: expected origins [..., 3] and dirs [..., R, 3], got "
                         f"{origins.shape} and {dirs.shape}")
    chunk = None if broad_phase else brute_force_chunk

    def core(o, d):
        return _cast_single(scene, o, d, max_range, broad_phase, max_boxes,
                            max_cylinders, chunk)

    return _vmap_leading(core, origins, dirs)


def cast_rays(scene: Scene, origins: jax.Array, dirs: jax.Array,
              max_range: float | jax.Array, *, broad_phase: bool = True,
              max_boxes: int = 16, max_cylinders: int = 16) -> jax.Array:
    """Distances ``[..., R]`` along unit ``dirs [..., R, 3]`` from ``origins [..., 3]``.

    Clipped to ``max_range``; 0 when an origin is inside an obstacle or below ground. See
    :func:`cast_rays_with_overflow` for the arguments and the broad-phase overflow flag.
    """
    dist, _ = cast_rays_with_overflow(scene, origins, dirs, max_range,
                                      broad_phase=broad_phase, max_boxes=max_boxes,
                                      max_cylinders=max_cylinders)
    return dist
