"""Analytic ray casting against a :class:`~uavjax.scenes.Scene`: boxes, cylinders,
ground.

Pure, jittable and vmappable; static shapes; float32; finite inputs never give NaN.

Obstacles are closed sets: boxes (axis-aligned, or rotated by a yaw about the vertical
when the scene has ``box_yaw``; any centre height), vertical cylinders (side, top cap and
bottom cap; standing on z = 0, or from ``cyl_base`` up) and the half-space z ≤ 0 under
the ground plane. A yawed box is cast in its own frame (the ray's origin and direction
rotated by −yaw); a scene without yaws and bases takes the axis-aligned code unchanged. A ray ``origin + t · dir`` (t ≥ 0) returns the smallest t
at which it meets any of them, clipped to ``max_range``; an origin inside an obstacle or
on / below the ground gives 0. Invalid (padding) rows are never hit.

Each obstacle is the intersection of intervals of t: three slabs for a box; for a
cylinder the infinite cylinder and the slab 0 ≤ z ≤ height. Faces, edges and caps
therefore need no special cases. Division by zero is handled explicitly: a direction
component with magnitude below ``_TINY`` is replaced by ``_TINY`` (the ray moves by less
than 1e-17 m over any range used here), and every slab is widened by ``_EPS`` (1e-12 m)
after its bounds are taken relative to the origin. So a ray parallel to an axis has a
finite, huge slab parameter instead of 0/0 or ±inf, and a ray lying exactly in a face
plane (grazing a face or a cap) gets the closed-set answer, i.e. touches it. For a
vertical ray the side of a cylinder is handled explicitly. Ranges up to 1e6 m.

Cost: with ``broad_phase=True`` (default) each origin keeps only its ``max_boxes`` /
``max_cylinders`` nearest obstacles within ``max_range`` (:func:`uavjax.scenes.nearby`,
O(Kb + Kc) per origin) and tests its R rays against those: O(R·M), not O(R·K).
:func:`cast_rays_with_overflow` also returns ``overflow``, set when more obstacles lay
within range than the capacity held, so the answer may differ from brute force. For
fewer than ``BROAD_PHASE_MIN_RAYS`` rays per origin (the 12 range sensors) brute force,
O(R·K) with small R, is cheaper than the broad phase itself and is used instead.

Layout (measured on CPU; see ``benchmarks/README.md``): the obstacles are visited by a
``lax.scan`` that carries the best distance ``[R]``, one obstacle a step (unrolled), with
the rays as separate x / y / z arrays. That keeps everything in one fused loop;
materialising an ``[R, M]`` pair tensor and reducing it, or keeping a trailing axis of
size 3, ran several times slower. The depth camera (``unroll_all=FULL_UNROLL_MAX``)
unrolls that scan completely over the broad phase's rows, one fused pass over its rays.
:func:`cast_tiles_with_overflow` casts rays grouped in tiles (a camera raster's patches),
each tile against only the broad-phase obstacles whose bounding sphere meets its cone.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp

from uavjax import scenes as scenes_lib
from uavjax.scenes import Scene

#: Direction components smaller than this in magnitude are treated as this (no 0/0).
_TINY = 1e-20
#: Slabs are widened by this (m): with ``1 / _TINY`` a bound on a face plane maps to
#: ``_EPS / _TINY`` = 1e8 m, beyond any range, instead of 0.
_EPS = 1e-12
#: A ray whose squared horizontal component is below this counts as exactly vertical for
#: cylinder sides: over a range L it drifts sideways by less than 1e-6 · L (3e-5 m at
#: 30 m), and 1 / (dx² + dy²) stays finite.
_VERTICAL = 1e-12
#: Obstacles per unrolled ``lax.scan`` step (``obstacle_loop="scan"``).
SCAN_UNROLL = 8
#: The depth camera's ``unroll_all``: a fold over at most this many obstacles (the broad
#: phase's capacities) is unrolled completely, so XLA fuses every obstacle into one loop
#: over the rays and the best distance stays in registers instead of streaming through
#: memory once per scan step (measured on CPU: 3× faster at 1024 cameras, where the
#: ``[N, R]`` arrays no longer fit the caches). Same operations in the same order; XLA's
#: larger fusion may round differently (≤ 1 ulp of the distance measured), so it is off
#: (0) by default and the range sensors keep their results to the bit.
FULL_UNROLL_MAX = 64
#: With fewer rays per origin than this, ``broad_phase=True`` casts by brute force: the
#: broad phase costs about as much per obstacle as 13–30 ray-obstacle tests (measured
#: on CPU, 64–4096 boxes; benchmarks/README.md), so for the 12 range sensors brute force
#: is faster at every scene size measured — and exact.
BROAD_PHASE_MIN_RAYS = 32

ObstacleLoop = Literal["scan", "broadcast"]


# Select-based min / max: XLA's NaN-propagating minimum / maximum cost more on CPU, and
# no operand here can be NaN.
def _min(a, b):
    return jnp.where(a < b, a, b)


def _max(a, b):
    return jnp.where(a > b, a, b)


class _Rays(NamedTuple):
    """The R rays of one origin as per-component ``[R]`` arrays (struct of arrays)."""

    origin: jax.Array  # [3]
    dx: jax.Array  # safe direction components
    dy: jax.Array
    dz: jax.Array
    ix: jax.Array  # their inverses
    iy: jax.Array
    iz: jax.Array
    inv_a: jax.Array  # 1 / (dx² + dy²) (1 for vertical rays)
    inv_sqrt_a: jax.Array
    vertical: jax.Array  # bool: never enters a cylinder through its side


def _prepare(origin: jax.Array, dirs: jax.Array) -> _Rays:
    """Per-ray quantities shared by all obstacles: ``origin [3]``, ``dirs [R, 3]``."""
    d = jnp.where(jnp.abs(dirs) < _TINY, _TINY, dirs)
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    a = dx * dx + dy * dy
    vertical = a < _VERTICAL
    a = jnp.where(vertical, 1.0, a)
    return _Rays(
        origin,
        dx,
        dy,
        dz,
        1.0 / dx,
        1.0 / dy,
        1.0 / dz,
        1.0 / a,
        jax.lax.rsqrt(a),
        vertical,
    )


def _box(
    rays: _Rays, best: jax.Array, lo: jax.Array, hi: jax.Array, valid: jax.Array
) -> jax.Array:
    """Updates ``best [R]`` with one box, given relative to the origin.

    Args:
      lo, hi: ``[3]`` box corners minus the ray origin (differences taken once per box,
        which keeps float32 error relative to the distance, not to the coordinates).
      valid: ``[]``.
    """
    t_near = jnp.zeros_like(best)
    t_far = jnp.where(valid, best, -1.0)
    for lo_k, hi_k, inv_k in (
        (lo[0], hi[0], rays.ix),
        (lo[1], hi[1], rays.iy),
        (lo[2], hi[2], rays.iz),
    ):
        a, b = lo_k * inv_k, hi_k * inv_k
        t_near = _max(t_near, _min(a, b))
        t_far = _min(t_far, _max(a, b))
    return jnp.where(t_near <= t_far, t_near, best)


def _yawed_box(
    rays: _Rays,
    best: jax.Array,
    cx: jax.Array,
    cy: jax.Array,
    lo_z: jax.Array,
    hi_z: jax.Array,
    half_x: jax.Array,
    half_y: jax.Array,
    cos: jax.Array,
    sin: jax.Array,
    valid: jax.Array,
) -> jax.Array:
    """Updates ``best [R]`` with one box rotated by a yaw about its vertical axis.

    The ray is taken into the box's frame (origin and direction rotated by −yaw), where
    the box is three slabs as in :func:`_box`; the vertical slab is unchanged.

    Args:
      cx, cy: ``[]`` box centre minus the ray origin (x, y, world frame).
      lo_z, hi_z: ``[]`` bottom and top of the box minus the origin's z, widened.
      half_x, half_y: ``[]`` half extents along the box's own axes.
      cos, sin: ``[]`` of the yaw.
      valid: ``[]``.
    """
    # Centre in the box frame, and the rays' directions there (safe inverses as in
    # ``_prepare``: components below _TINY are _TINY).
    ux = cos * cx + sin * cy
    uy = cos * cy - sin * cx
    lx = cos * rays.dx + sin * rays.dy
    ly = cos * rays.dy - sin * rays.dx
    ix = 1.0 / jnp.where(jnp.abs(lx) < _TINY, _TINY, lx)
    iy = 1.0 / jnp.where(jnp.abs(ly) < _TINY, _TINY, ly)
    t_near = jnp.zeros_like(best)
    t_far = jnp.where(valid, best, -1.0)
    for lo_k, hi_k, inv_k in (
        ((ux - half_x) - _EPS, (ux + half_x) + _EPS, ix),
        ((uy - half_y) - _EPS, (uy + half_y) + _EPS, iy),
        (lo_z, hi_z, rays.iz),
    ):
        a, b = lo_k * inv_k, hi_k * inv_k
        t_near = _max(t_near, _min(a, b))
        t_far = _min(t_far, _max(a, b))
    return jnp.where(t_near <= t_far, t_near, best)


def _cylinder(
    rays: _Rays,
    best: jax.Array,
    rx: jax.Array,
    ry: jax.Array,
    radius: jax.Array,
    z_lo: jax.Array,
    z_hi: jax.Array,
    valid: jax.Array,
) -> jax.Array:
    """Updates ``best [R]`` with one vertical cylinder, given relative to the origin.

    Args:
      rx, ry: ``[]`` ray origin minus the cylinder axis (x, y).
      radius: ``[]``.
      z_lo, z_hi: ``[]`` bottom (ground) and top of the cylinder minus the origin's z.
      valid: ``[]``.
    """
    # Closest approach of the horizontal projection to the axis: parameter, distance.
    t_mid = -(rx * rays.dx + ry * rays.dy) * rays.inv_a
    perp = jnp.abs(rx * rays.dy - ry * rays.dx) * rays.inv_sqrt_a
    # (r − p)(r + p) rather than r² − p²: an accurate half chord near tangency.
    disc = (radius - perp) * (radius + perp)
    half_chord = jnp.sqrt(_max(disc, 0.0)) * rays.inv_sqrt_a
    inside_axis = rx * rx + ry * ry <= radius * radius
    side_ok = jnp.where(rays.vertical, inside_axis, disc >= 0.0)
    t0 = jnp.where(rays.vertical, -jnp.inf, t_mid - half_chord)
    t1 = jnp.where(rays.vertical, jnp.inf, t_mid + half_chord)
    a, b = z_lo * rays.iz, z_hi * rays.iz
    t_near = _max(_max(t0, _min(a, b)), 0.0)
    t_far = _min(_min(t1, _max(a, b)), best)
    return jnp.where(valid & side_ok & (t_near <= t_far), t_near, best)


def _ground(rays: _Rays, best: jax.Array) -> jax.Array:
    """Updates ``best [R]`` with the ground half-space z ≤ 0 (0 on or below it)."""
    z = rays.origin[2]
    down = rays.dz < 0.0
    t = z / jnp.where(down, -rays.dz, 1.0)
    t = jnp.where(down, _min(t, best), best)
    return jnp.where(z <= 0.0, 0.0, t)


def _fold(
    step,
    rays: _Rays,
    best: jax.Array,
    rows: tuple[jax.Array, ...],
    loop: ObstacleLoop,
    unroll: int,
    unroll_all: int = 0,
) -> jax.Array:
    """Applies ``step(rays, best, *row)`` for each obstacle row of ``rows [M, ...]``.

    ``"scan"`` carries ``best`` through a ``lax.scan`` over rows, unrolled completely
    (straight-line code) for at most ``unroll_all`` rows; ``"broadcast"`` evaluates
    every obstacle at once (an ``[M, R]`` tensor) and takes the minimum.
    """
    if rows[0].shape[0] == 0:
        return best
    if rows[0].shape[0] <= unroll_all:
        unroll = rows[0].shape[0]
    if loop == "broadcast":
        per_obstacle = jax.vmap(step, in_axes=(None, None) + (0,) * len(rows))(
            rays, best, *rows
        )
        return jnp.min(per_obstacle, axis=0)

    def body(carry, row):
        return step(rays, carry, *row), None

    best, _ = jax.lax.scan(
        body, best, rows, unroll=max(1, min(unroll, rows[0].shape[0]))
    )
    return best


def broad_phase_applies(scene: Scene, rays: int, broad_phase: bool, max_boxes: int,
                        max_cylinders: int,
                        min_rays: int = BROAD_PHASE_MIN_RAYS) -> bool:
    """Whether the caster cuts ``scene`` to its nearest obstacles for ``rays`` rays
    per origin (static): only where it can pay: a scene within capacity is exact as it
    is, and for few rays brute force is cheaper (``BROAD_PHASE_MIN_RAYS``)."""
    return (broad_phase and rays >= min_rays
            and (scene.num_boxes > max_boxes or scene.num_cylinders > max_cylinders))


def _cast_single(
    scene: Scene,
    origin: jax.Array,
    dirs: jax.Array,
    max_range,
    broad_phase: bool,
    max_boxes: int,
    max_cylinders: int,
    min_rays: int,
    loop: ObstacleLoop,
    unroll: int,
    unroll_all: int = 0,
) -> tuple[jax.Array, jax.Array]:
    """Single-origin core: ``origin [3]``, ``dirs [R, 3]`` → (``[R]``, overflow)."""
    origin = jnp.asarray(origin, jnp.float32)
    dirs = jnp.asarray(dirs, jnp.float32)
    max_range = jnp.asarray(max_range, jnp.float32)
    if broad_phase_applies(scene, dirs.shape[0], broad_phase, max_boxes,
                           max_cylinders, min_rays):
        scene, overflow = scenes_lib.nearby(
            scene, origin, max_range, max_boxes, max_cylinders
        )
    else:
        overflow = jnp.zeros((), bool)
    rays = _prepare(origin, dirs)
    best = _ground(rays, jnp.broadcast_to(max_range, dirs.shape[:1]))
    rel = scene.box_center - origin
    if scene.box_yaw is None:
        best = _fold(
            _box,
            rays,
            best,
            ((rel - scene.box_half) - _EPS, (rel + scene.box_half) + _EPS,
             scene.box_valid),
            loop,
            unroll,
            unroll_all,
        )
    else:
        h = scene.box_half
        rows = (rel[:, 0], rel[:, 1], (rel[:, 2] - h[:, 2]) - _EPS,
                (rel[:, 2] + h[:, 2]) + _EPS, h[:, 0], h[:, 1], jnp.cos(scene.box_yaw),
                jnp.sin(scene.box_yaw), scene.box_valid)
        best = _fold(_yawed_box, rays, best, rows, loop, unroll, unroll_all)
    rxy = origin[:2] - scene.cyl_center
    if scene.cyl_base is None:
        z_lo = jnp.broadcast_to(-origin[2] - _EPS, scene.cyl_height.shape)
        z_hi = (scene.cyl_height - origin[2]) + _EPS
    else:
        z_lo = (scene.cyl_base - origin[2]) - _EPS
        z_hi = ((scene.cyl_base + scene.cyl_height) - origin[2]) + _EPS
    best = _fold(
        _cylinder,
        rays,
        best,
        (rxy[:, 0], rxy[:, 1], scene.cyl_radius, z_lo, z_hi, scene.cyl_valid),
        loop,
        unroll,
        unroll_all,
    )
    return best, overflow


def _vmap_leading(fn, origins: jax.Array, dirs: jax.Array):
    """Maps ``fn(origin [3], dirs [R, 3]) -> ([R], [])`` over the leading dims.

    The one place that batches the single-origin core. An argument is mapped only along
    the leading dims it has (size > 1) and passed unmapped along the others, so one
    origin with many direction sets runs its broad phase once, and directions shared by
    many origins are never copied per origin.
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


def cast_rays_with_overflow(
    scene: Scene,
    origins: jax.Array,
    dirs: jax.Array,
    max_range: float | jax.Array,
    *,
    broad_phase: bool = True,
    max_boxes: int = 16,
    max_cylinders: int = 16,
    broad_phase_min_rays: int = BROAD_PHASE_MIN_RAYS,
    obstacle_loop: ObstacleLoop = "scan",
    unroll: int = SCAN_UNROLL,
    unroll_all: int = 0,
) -> tuple[jax.Array, jax.Array]:
    """Ray distances and the broad-phase overflow flag.

    Args:
      scene: one (unbatched) scene; ``vmap`` this function for a batch of scenes.
      origins: ``[..., 3]`` ray origins (m).
      dirs: ``[..., R, 3]`` unit directions. Leading dims broadcast with those of
        ``origins``: e.g. origins ``[N, 3]`` with dirs ``[R, 3]`` or ``[N, R, 3]``.
        (Non-unit directions give distances in units of their length.)
      max_range: ``[]`` range (m): distances are clipped to it, and the broad phase keeps
        the obstacles within it.
      broad_phase: keep only the nearest obstacles of each origin (module doc); False is
        brute force over every obstacle. It is also skipped (static decision) where it
        cannot pay: a scene within capacity, or fewer than ``broad_phase_min_rays``
        rays per origin.
      max_boxes, max_cylinders: broad-phase capacities (static).
      broad_phase_min_rays: see ``BROAD_PHASE_MIN_RAYS``; 0 always uses it.
      obstacle_loop: ``"scan"`` (default, fastest measured) or ``"broadcast"``.
      unroll: obstacles per unrolled scan step.
      unroll_all: unroll the scan completely where it has at most this many obstacles
        (static; the depth camera passes ``FULL_UNROLL_MAX``; 0 never).

    Returns:
      ``(dist [..., R], overflow [...])``: distances in [0, max_range] (0 inside an
      obstacle or on / below the ground), and whether the broad phase of that origin
      dropped an obstacle within range (always False when brute force).
    """
    origins = jnp.asarray(origins, jnp.float32)
    dirs = jnp.asarray(dirs, jnp.float32)
    if (
        origins.ndim < 1
        or origins.shape[-1] != 3
        or dirs.ndim < 2
        or dirs.shape[-1] != 3
    ):
        raise ValueError(
            f"cast_rays: expected origins [..., 3] and dirs [..., R, 3], "
            f"got {origins.shape} and {dirs.shape}"
        )
    if obstacle_loop not in ("scan", "broadcast"):
        raise ValueError(
            f"cast_rays: obstacle_loop must be 'scan' or 'broadcast', got "
            f"{obstacle_loop!r}"
        )

    def core(o, d):
        return _cast_single(
            scene,
            o,
            d,
            max_range,
            broad_phase,
            max_boxes,
            max_cylinders,
            broad_phase_min_rays,
            obstacle_loop,
            unroll,
            unroll_all,
        )

    return _vmap_leading(core, origins, dirs)


def cast_rays(
    scene: Scene,
    origins: jax.Array,
    dirs: jax.Array,
    max_range: float | jax.Array,
    *,
    broad_phase: bool = True,
    max_boxes: int = 16,
    max_cylinders: int = 16,
    broad_phase_min_rays: int = BROAD_PHASE_MIN_RAYS,
    obstacle_loop: ObstacleLoop = "scan",
    unroll: int = SCAN_UNROLL,
) -> jax.Array:
    """Distances ``[..., R]`` along unit ``dirs [..., R, 3]`` from ``origins [..., 3]``.

    Clipped to ``max_range``; 0 when an origin is inside an obstacle or below ground.
    Arguments as for :func:`cast_rays_with_overflow`, which also returns the broad-phase
    overflow flag.
    """
    dist, _ = cast_rays_with_overflow(
        scene,
        origins,
        dirs,
        max_range,
        broad_phase=broad_phase,
        max_boxes=max_boxes,
        max_cylinders=max_cylinders,
        broad_phase_min_rays=broad_phase_min_rays,
        obstacle_loop=obstacle_loop,
        unroll=unroll,
    )
    return dist


def _bounding_spheres(scene: Scene) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Centres ``[Kb, 3]``, ``[Kc, 3]`` and radii ``[Kb]``, ``[Kc]`` of spheres holding
    each box (any yaw) and each cylinder (standing on z = 0 or on ``cyl_base``)."""
    box_r = jnp.linalg.norm(scene.box_half, axis=-1)
    base = (jnp.zeros_like(scene.cyl_height) if scene.cyl_base is None
            else scene.cyl_base)
    half_h = 0.5 * scene.cyl_height
    cyl_c = jnp.concatenate([scene.cyl_center, (base + half_h)[:, None]], -1)
    cyl_r = jnp.sqrt(jnp.square(scene.cyl_radius) + jnp.square(half_h))
    return scene.box_center, cyl_c, box_r, cyl_r


#: Angular slack (rad) of the tile cone test: float32 rounding of the angles is ~1e-6.
_CONE_SLACK = 1e-4


def _in_cone(center: jax.Array, radius: jax.Array, valid: jax.Array, axis: jax.Array,
             half_angle: jax.Array) -> jax.Array:
    """Whether spheres ``center [K, 3]`` (relative to the apex), ``radius [K]`` meet the
    cones of ``axis [T, 3]`` (unit), ``half_angle [T]``: ``[T, K]``, conservative."""
    dist = jnp.linalg.norm(center, axis=-1)  # [K]
    cos_phi = (axis @ center.T) / jnp.where(dist > 0.0, dist, 1.0)  # [T, K]
    phi = jnp.arccos(jnp.clip(cos_phi, -1.0, 1.0))
    beta = jnp.arcsin(jnp.clip(radius / jnp.where(dist > 0.0, dist, 1.0), 0.0, 1.0))
    inside = dist <= radius
    meets = phi <= half_angle[:, None] + beta[None] + _CONE_SLACK
    return valid[None] & (inside[None] | meets)


def _pick(hit: jax.Array, key: jax.Array, capacity: int):
    """Per tile, the ``capacity`` hit rows nearest first: ``(rows [T, m], ok [T, m],
    overflow [T])`` from ``hit [T, K]`` and the rows' sort key ``[K]`` (distance)."""
    m = min(capacity, hit.shape[1])
    score = jnp.where(hit, -key[None], -jnp.inf)
    neg, rows = jax.lax.top_k(score, m)
    return rows, neg > -jnp.inf, jnp.sum(hit, axis=1) > m


def cast_tiles_with_overflow(
    scene: Scene,
    origin: jax.Array,
    dirs: jax.Array,
    axis: jax.Array,
    half_angle: jax.Array,
    max_range: float | jax.Array,
    *,
    max_boxes: int = 16,
    max_cylinders: int = 16,
    tile_boxes: int = 8,
    tile_cylinders: int = 8,
) -> tuple[jax.Array, jax.Array]:
    """Rays in tiles (a camera's raster cut into patches) with per-tile obstacle lists.

    The broad phase of :func:`cast_rays_with_overflow` keeps the ``max_boxes`` /
    ``max_cylinders`` obstacles nearest ``origin`` within ``max_range``; then each tile
    keeps, of those, the ``tile_boxes`` / ``tile_cylinders`` nearest whose bounding sphere
    meets the tile's cone (apex ``origin``, ``axis``, ``half_angle``: every ray of the
    tile lies within it), and its rays are tested against those alone. An obstacle no
    ray of a tile can reach is thus never tested (behind the camera, outside the view,
    beside the tile), and the distances equal :func:`cast_rays`' wherever neither list
    overflowed; ``overflow`` says when one did (the broad phase's, or a tile's).

    Args:
      scene: one scene.
      origin: ``[3]``.
      dirs: ``[T, P, 3]`` unit directions, tile by tile.
      axis: ``[T, 3]`` unit cone axes; half_angle: ``[T]`` (rad) bounding each tile.
      max_range: ``[]``.
      max_boxes, max_cylinders: broad-phase capacities (static).
      tile_boxes, tile_cylinders: per-tile capacities (static).

    Returns:
      ``(dist [T, P], overflow [])``.
    """
    origin = jnp.asarray(origin, jnp.float32)
    dirs = jnp.asarray(dirs, jnp.float32)
    max_range = jnp.asarray(max_range, jnp.float32)
    if scene.num_boxes > max_boxes or scene.num_cylinders > max_cylinders:
        scene, overflow = scenes_lib.nearby(scene, origin, max_range, max_boxes,
                                            max_cylinders)
    else:
        overflow = jnp.zeros((), bool)
    box_c, cyl_c, box_r, cyl_r = _bounding_spheres(scene)
    hit_b = _in_cone(box_c - origin, box_r, scene.box_valid, axis, half_angle)
    hit_c = _in_cone(cyl_c - origin, cyl_r, scene.cyl_valid, axis, half_angle)
    # Nearest first by the sphere's distance (a tile's list holds the nearest).
    ib, ok_b, over_b = _pick(hit_b, jnp.linalg.norm(box_c - origin, axis=-1),
                             tile_boxes)
    ic, ok_c, over_c = _pick(hit_c, jnp.linalg.norm(cyl_c - origin, axis=-1),
                             tile_cylinders)
    overflow = overflow | jnp.any(over_b) | jnp.any(over_c)

    def tile(d, ib_t, ok_t, ic_t, okc_t):
        sub = scenes_lib.take_rows(scene, ib_t, ok_t & scene.box_valid[ib_t], ic_t,
                                   okc_t & scene.cyl_valid[ic_t])
        dist, _ = _cast_single(sub, origin, d, max_range, False, max_boxes,
                               max_cylinders, 0, "scan", SCAN_UNROLL, FULL_UNROLL_MAX)
        return dist

    return jax.vmap(tile)(dirs, ib, ok_b, ic, ok_c), overflow
