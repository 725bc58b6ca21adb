"""UAV sensors (SPEC §3): 12 range sensors and a forward depth camera, by ray casting.

Sensors are mounted in the heading frame, levelled: *forward* is the horizontal heading,
*left* is forward turned 90° counter-clockwise seen from above (ENU: +x → +y), *up* is
+z. A direction at yaw ψ (positive = counter-clockwise, towards left) and pitch θ
(positive = up) is ``cos θ (cos ψ · forward + sin ψ · left) + sin θ · up``.

Range sensors, in this fixed order (``SENSOR_YAW_DEG``, ``SENSOR_PITCH_DEG``):

* 0: d₁, straight down (yaw 0, pitch −90°), ``DOWN``;
* 1–4: yaw 0 at pitch −60, −30, +30, +60°;
* 5–11: the 7 horizontal sensors (pitch 0) at yaw −90, −60, −30, 0, 30, 60, 90°
  (``HORIZONTAL``, yaws ``HORIZONTAL_YAW_DEG``; 8 looks straight ahead, ``FORWARD``).

Depth camera: pinhole looking along the heading, ``depth_fov_deg`` horizontal field of
view, square pixels; row 0 is the top of the image and column 0 the left. A pixel holds
the planar depth (distance along the optical axis), clipped at ``depth_max`` and divided
by it, so it lies in [0, 1]. Its rays are cast against the broad phase's obstacles in
``CAMERA_CHUNKS`` steps of a loop, each one fused pass over its rays
(``raycast.FULL_UNROLL_MAX``); with ``depth_tile`` > 0, tile by tile against
per-tile lists (:func:`uavjax.raycast.cast_tiles_with_overflow`), exact unless the
overflow flag says otherwise.

Every function is pure and jittable (``cfg`` is static: a frozen, hashable dataclass);
batch over envs with ``jax.vmap``.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from uavjax import raycast
from uavjax import scenes as scenes_lib
from uavjax.config import bounded
from uavjax.scenes import Scene

#: Number of range sensors.
NUM_RANGE_SENSORS = 12
#: Yaw of each range sensor relative to the heading (°, positive counter-clockwise).
SENSOR_YAW_DEG = (0.0, 0.0, 0.0, 0.0, 0.0, -90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)
#: Pitch of each range sensor (°, positive up).
SENSOR_PITCH_DEG = (-90.0, -60.0, -30.0, 30.0, 60.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
#: Index of d₁, the vertical (straight down) distance sensor.
DOWN = 0
#: The 7 horizontal sensors, ordered by yaw from −90° (right) to +90° (left).
HORIZONTAL = slice(5, 12)
#: Yaw of the horizontal sensors (°), in the order of ``HORIZONTAL``.
HORIZONTAL_YAW_DEG = SENSOR_YAW_DEG[HORIZONTAL]
#: Index of the horizontal sensor looking straight ahead.
FORWARD = 8


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Range sensors, depth camera and their noise (env config key ``sensors``)."""

    range: float = bounded(30.0, 0.0, lo_open=True, doc="range-sensor range (m)")
    depth_width: int = bounded(48, 1, 1024, doc="depth image width (pixels)")
    depth_height: int = bounded(48, 1, 1024, doc="depth image height (pixels)")
    depth_fov_deg: float = bounded(
        90.0, 1.0, 170.0, doc="horizontal field of view (°); square pixels"
    )
    depth_max: float = bounded(
        20.0, 0.0, lo_open=True, doc="depth is clipped here and divided by it (m)"
    )
    range_noise_std: float = bounded(0.0, 0.0, doc="Gaussian reading noise std (m)")
    dropout_prob: float = bounded(
        0.0, 0.0, 1.0, doc="chance a reading drops out (reads max range)"
    )
    depth_noise_k: float = bounded(
        0.0, 0.0, doc="stereo depth noise: std k·d² (1/m) on pixels that hit"
    )
    depth_invalid_prob: float = bounded(
        0.0, 0.0, 1.0, doc="chance a depth pixel is invalid (reads depth_invalid_value)"
    )
    depth_invalid_value: str = bounded(
        "max", choices=("max", "zero"), doc="what an invalid pixel reads: 1 or 0"
    )
    max_boxes: int = bounded(16, 1, 65536, doc="broad-phase box capacity per UAV")
    max_cylinders: int = bounded(
        16, 1, 65536, doc="broad-phase cylinder capacity per UAV"
    )
    broad_phase: bool = bounded(True, doc="False: brute force over all obstacles")
    depth_tile: int = bounded(
        0, 0, 1024, doc="depth: tile side (pixels) with per-tile obstacle lists; 0 off"
    )
    depth_tile_capacity: int = bounded(
        8, 1, 65536, doc="depth tiles: boxes and cylinders kept per tile (each)"
    )

    @property
    def depth_ray_range(self) -> float:
        """Length (m) of the longest camera ray (a corner) reaching ``depth_max``."""
        return self.depth_max / float(_camera_local(self)[1].min())


def _local_directions(yaw_deg, pitch_deg) -> np.ndarray:
    """Heading-frame unit vectors (forward, left, up) ``[n, 3]``; angles in °."""
    yaw, pitch = np.deg2rad(yaw_deg), np.deg2rad(pitch_deg)
    v = np.stack(
        [np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], -1
    )
    # Exact zeros (e.g. straight down is exactly (0, 0, -1)) instead of 6e-17.
    v[np.abs(v) < 1e-12] = 0.0
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


#: Range-sensor directions in the heading frame (forward, left, up): ``[12, 3]``.
SENSOR_DIRECTIONS_LOCAL = _local_directions(SENSOR_YAW_DEG, SENSOR_PITCH_DEG)


def heading_frame(heading: jax.Array) -> jax.Array:
    """Rows forward, left, up of the levelled heading frame: ``[..., 3, 3]``.

    ``heading [..., 3]`` need not be unit or horizontal: its horizontal part is
    normalised (a zero heading falls back to +x rather than NaN).
    """
    heading = jnp.asarray(heading, jnp.float32)
    hx, hy = heading[..., 0], heading[..., 1]
    n = jnp.hypot(hx, hy)
    ok = n > 1e-9
    n = jnp.where(ok, n, 1.0)
    fx, fy = jnp.where(ok, hx / n, 1.0), jnp.where(ok, hy / n, 0.0)
    zero, one = jnp.zeros_like(fx), jnp.ones_like(fx)
    forward = jnp.stack([fx, fy, zero], -1)
    left = jnp.stack([-fy, fx, zero], -1)
    up = jnp.stack([zero, zero, one], -1)
    return jnp.stack([forward, left, up], -2)


def _to_world(local: np.ndarray, heading: jax.Array) -> jax.Array:
    """``local [n, 3]`` heading-frame vectors → world ``[..., n, 3]``."""
    frame = heading_frame(heading)
    return jnp.einsum("nk,...kj->...nj", jnp.asarray(local, jnp.float32), frame)


def sensor_directions(heading: jax.Array) -> jax.Array:
    """Unit directions of the 12 range sensors: ``heading [..., 3]`` → ``[..., 12, 3]``.

    Order as in ``SENSOR_YAW_DEG`` / ``SENSOR_PITCH_DEG`` (module doc).
    """
    return _to_world(SENSOR_DIRECTIONS_LOCAL, heading)


def _camera_local(cfg: SensorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Unit pinhole rays in the heading frame ``[H·W, 3]`` and their forward cosines."""
    w, h = cfg.depth_width, cfg.depth_height
    focal = (w / 2) / math.tan(math.radians(cfg.depth_fov_deg) / 2)  # pixels
    # Pixel centres; column 0 on the left (+left), row 0 at the top (+up).
    u = -(np.arange(w) + 0.5 - w / 2) / focal
    v = -(np.arange(h) + 0.5 - h / 2) / focal
    uu, vv = np.meshgrid(u, v)  # [H, W]
    rays = np.stack([np.ones_like(uu), uu, vv], -1).reshape(-1, 3)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    return rays, rays[:, 0].copy()


def camera_directions(heading: jax.Array, cfg: SensorConfig) -> jax.Array:
    """Unit ray of every depth pixel: ``heading [..., 3]`` → ``[..., H, W, 3]``.

    Row 0 is the top of the image, column 0 the left; the optical axis is the heading.
    """
    local, _ = _camera_local(cfg)
    dirs = _to_world(local, heading)
    return dirs.reshape(*dirs.shape[:-2], cfg.depth_height, cfg.depth_width, 3)


def _corrupt(
    reading: jax.Array, max_value: float, cfg: SensorConfig, key: jax.Array | None
) -> jax.Array:
    """Gaussian noise (clipped to [0, max]) and dropouts (read ``max_value``)."""
    if key is None or (cfg.range_noise_std == 0.0 and cfg.dropout_prob == 0.0):
        return reading
    k_noise, k_drop = jax.random.split(key)
    if cfg.range_noise_std > 0.0:
        noise = cfg.range_noise_std * jax.random.normal(k_noise, reading.shape)
        reading = jnp.clip(reading + noise, 0.0, max_value)
    if cfg.dropout_prob > 0.0:
        drop = jax.random.bernoulli(k_drop, cfg.dropout_prob, reading.shape)
        reading = jnp.where(drop, max_value, reading)
    return reading


@struct.dataclass
class SensorNoise:
    """Sensor noise levels that may differ per env (domain randomisation), as data.

    Attributes:
      range_std: ``[]`` Gaussian std of the range readings (m), replacing
        ``SensorConfig.range_noise_std`` for the range sensors.
      depth_k: ``[]`` stereo depth-noise coefficient (1/m), replacing
        ``SensorConfig.depth_noise_k``.
    """

    range_std: jax.Array
    depth_k: jax.Array


def _range_noise(
    reading: jax.Array, max_value: float, std: jax.Array, key: jax.Array
) -> jax.Array:
    """``reading`` plus Gaussian noise of a traced ``std`` (m), clipped to [0, max]."""
    noise = std * jax.random.normal(key, reading.shape)
    return jnp.clip(reading + noise, 0.0, max_value)


def stereo_depth_noise(
    planar: jax.Array,
    cfg: SensorConfig,
    key: jax.Array | None,
    depth_k: jax.Array | None = None,
) -> jax.Array:
    """A stereo camera's depth errors on planar depths ``planar [...]`` (m, in
    ``[0, depth_max]``), after :func:`_corrupt`'s Gaussian noise and dropouts:

    * pixels that hit something (``planar < depth_max``) get Gaussian noise of std
      ``k·d²`` (stereo: the disparity error is constant, so the depth error grows with
      the square of the distance), clipped to ``[0, depth_max]``; pixels with no return
      stay at ``depth_max``. ``k`` is ``cfg.depth_noise_k``, or the traced ``depth_k``
      (per-env noise) when given;
    * each pixel is invalid with probability ``depth_invalid_prob`` and then reads
      ``depth_max`` (``depth_invalid_value: max``, normalised 1) or 0 (``zero``).

    The identity without a key or with both off (``depth_k`` None and the config's 0).
    """
    noisy = depth_k is not None or cfg.depth_noise_k > 0.0
    if key is None or not (noisy or cfg.depth_invalid_prob > 0.0):
        return planar
    k_noise, k_invalid = jax.random.split(key)
    if noisy:
        k = cfg.depth_noise_k if depth_k is None else depth_k
        eps = jax.random.normal(k_noise, planar.shape)
        hit = planar < cfg.depth_max
        noisy_planar = jnp.clip(planar + k * planar * planar * eps, 0.0, cfg.depth_max)
        planar = jnp.where(hit, noisy_planar, planar)
    if cfg.depth_invalid_prob > 0.0:
        invalid = jax.random.bernoulli(k_invalid, cfg.depth_invalid_prob, planar.shape)
        value = cfg.depth_max if cfg.depth_invalid_value == "max" else 0.0
        planar = jnp.where(invalid, value, planar)
    return planar


def range_readings(
    scene: Scene,
    position: jax.Array,
    heading: jax.Array,
    cfg: SensorConfig,
    key: jax.Array | None = None,
    noise: SensorNoise | None = None,
) -> tuple[jax.Array, jax.Array]:
    """The 12 range readings and the broad-phase overflow flag.

    Args:
      scene: one scene.
      position: ``[3]`` UAV position (m).
      heading: ``[3]`` horizontal unit heading.
      cfg: sensor config (static).
      key: PRNG key for noise / dropout; None (or zero noise in ``cfg``) reads exactly.
      noise: per-env noise levels; its ``range_std`` replaces ``cfg.range_noise_std``
        (with ``key``; dropouts as configured).

    Returns:
      ``(readings [12], overflow [])``: distances in [0, ``cfg.range``] in the order of
      ``SENSOR_YAW_DEG`` (index 0 is d₁, straight down), and whether the broad phase
      dropped an obstacle within range. With the default
      ``raycast.BROAD_PHASE_MIN_RAYS`` (32 > 12) the sensors are cast by brute force,
      which is faster here and exact, so ``overflow`` is then always False.
    """
    dirs = sensor_directions(heading)
    dist, overflow = raycast.cast_rays_with_overflow(
        scene,
        position,
        dirs,
        cfg.range,
        broad_phase=cfg.broad_phase,
        max_boxes=cfg.max_boxes,
        max_cylinders=cfg.max_cylinders,
    )
    if noise is not None and key is not None:
        k_noise, k_drop = jax.random.split(key)
        dist = _range_noise(dist, cfg.range, noise.range_std, k_noise)
        return _corrupt(dist, cfg.range, dataclasses.replace(cfg, range_noise_std=0.0),
                        k_drop), overflow
    return _corrupt(dist, cfg.range, cfg, key), overflow


#: Below this horizontal distance (m) a point counts as straight above or below.
MIN_HORIZONTAL = 1e-3


def horizontal_direction(position: jax.Array, point: jax.Array, fallback: jax.Array
                         ) -> tuple[jax.Array, jax.Array]:
    """``(unit [3], distance [])``: the horizontal direction from ``position`` to
    ``point`` and the horizontal distance; ``fallback [3]`` when the point is within
    ``MIN_HORIZONTAL`` of straight above or below. Safe to differentiate."""
    delta = (point - position).at[2].set(0.0)
    dist = jnp.linalg.norm(delta)
    far = dist > MIN_HORIZONTAL
    return jnp.where(far, delta / jnp.where(far, dist, 1.0), fallback), dist


def bearing_reading(
    scene: Scene,
    position: jax.Array,
    heading: jax.Array,
    target: jax.Array,
    cfg: SensorConfig,
    key: jax.Array | None = None,
) -> jax.Array:
    """The range along the target's bearing ``[]`` (m): what blocks the way to the target.

    A horizontal ray from ``position`` towards the target's horizontal bearing (along
    ``heading [3]`` when the target is straight above or below), up to ``cfg.range``. An
    obstacle no nearer than the target's horizontal distance does not block the way, so
    the reading is then ``cfg.range`` (clear), as it is when nothing is within range.
    Noise and dropouts as for the range sensors. Not one of SPEC §3's sensors: the
    avoidance classifier reads it (``AvoidanceConfig.bearing_reading``).
    """
    direction, dist = horizontal_direction(position, target, heading)
    hit = raycast.cast_rays(scene, position, direction[None], cfg.range)[0]
    reading = jnp.where((dist > MIN_HORIZONTAL) & (hit < dist), hit, cfg.range)
    return _corrupt(reading[None], cfg.range, cfg, key)[0]


@functools.lru_cache(maxsize=16)
def _camera_tiles(cfg: SensorConfig):
    """The raster cut into ``depth_tile``-pixel squares (host, static): ``(pixels [T, P]``
    row-major pixel index per tile slot, a short tile padded with its first pixel;
    ``slot [H·W]`` where each pixel sits in the flattened ``[T·P]``; cone ``axis [T, 3]``
    in the heading frame; ``half_angle [T]`` (rad) holding every ray of the tile)."""
    w, h, s = cfg.depth_width, cfg.depth_height, cfg.depth_tile
    local, _ = _camera_local(cfg)
    tiles = []
    for r0 in range(0, h, s):
        for c0 in range(0, w, s):
            tiles.append([r * w + c for r in range(r0, min(r0 + s, h))
                          for c in range(c0, min(c0 + s, w))])
    p = max(len(t) for t in tiles)
    pixels = np.array([t + [t[0]] * (p - len(t)) for t in tiles], np.int32)
    slot = np.empty(h * w, np.int32)
    for i, t in enumerate(tiles):
        slot[t] = i * p + np.arange(len(t))
    rays = local[pixels]  # [T, P, 3]
    axis = rays.sum(1)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    cos = np.clip(np.einsum("tpk,tk->tp", rays, axis), -1.0, 1.0)
    return pixels, slot, axis, np.arccos(cos).max(1)


#: The depth camera's rays are cast in this many chunks, one ``lax.map`` step each.
#: A loop of several steps is what keeps XLA from splitting the cast: inside one large
#: env step it would otherwise materialise the per-ray reciprocals and every cylinder's
#: square root as ``[N, H·W]`` arrays and recompute the obstacle fold once per reader
#: of the raster (observation, ``info["depth"]``, history): 2.5× the flops of the cast
#: (``cost_analysis``) and 3× its CPU time in the env step (benchmarks/README.md). In
#: the loop's body the cast is one fused pass over the chunk's rays whose result is
#: written once. The distances are the same to the bit.
CAMERA_CHUNKS = 2


def _cast_chunks(scene: Scene, position: jax.Array, heading: jax.Array,
                 local: np.ndarray, cfg: SensorConfig) -> tuple[jax.Array, jax.Array]:
    """The camera's rays ``local [R, 3]`` (heading frame) cast against the broad
    phase's obstacles in ``CAMERA_CHUNKS`` steps: ``(dist [R], overflow [])``."""
    r = local.shape[0]
    chunks = CAMERA_CHUNKS if r >= CAMERA_CHUNKS else 1
    per = -(-r // chunks)
    # A short last chunk is padded with copies of ray 0 (cast, then dropped).
    loc = np.concatenate([local, np.repeat(local[:1], per * chunks - r, 0)])
    loc = jnp.asarray(loc.reshape(chunks, per, 3), jnp.float32)
    max_range = jnp.asarray(cfg.depth_ray_range, jnp.float32)
    # The broad phase once, outside the loop (the caster's own static decision).
    if raycast.broad_phase_applies(scene, r, cfg.broad_phase, cfg.max_boxes,
                                   cfg.max_cylinders):
        scene, overflow = scenes_lib.nearby(scene, jnp.asarray(position, jnp.float32),
                                            max_range, cfg.max_boxes, cfg.max_cylinders)
    else:
        overflow = jnp.zeros((), bool)
    frame = heading_frame(heading)

    def chunk(lc):
        # Element-wise rather than a dot, so that XLA fuses the directions into the
        # caster's loop over the rays instead of writing [R, 3] per camera.
        dirs = lc[:, 0:1] * frame[0] + lc[:, 1:2] * frame[1] + lc[:, 2:3] * frame[2]
        dist, _ = raycast.cast_rays_with_overflow(
            scene, position, dirs, max_range, broad_phase=False,
            unroll_all=raycast.FULL_UNROLL_MAX)
        return dist

    if chunks == 1:
        return chunk(loc[0])[:r], overflow
    return jax.lax.map(chunk, loc).reshape(-1)[:r], overflow


def _cast_camera(scene: Scene, position: jax.Array, heading: jax.Array,
                 cfg: SensorConfig) -> tuple[jax.Array, jax.Array]:
    """Camera ray distances ``[H·W]`` (row-major) and the overflow flag ``[]``."""
    local, _ = _camera_local(cfg)
    if cfg.depth_tile == 0:
        return _cast_chunks(scene, position, heading, local, cfg)
    pixels, slot, axis, half_angle = _camera_tiles(cfg)
    cap_b = cfg.max_boxes if cfg.broad_phase else scene.num_boxes
    cap_c = cfg.max_cylinders if cfg.broad_phase else scene.num_cylinders
    dist, overflow = raycast.cast_tiles_with_overflow(
        scene, position, _to_world(local[pixels].reshape(-1, 3), heading).reshape(
            pixels.shape + (3,)), _to_world(axis, heading), half_angle,
        cfg.depth_ray_range, max_boxes=cap_b, max_cylinders=cap_c,
        tile_boxes=cfg.depth_tile_capacity, tile_cylinders=cfg.depth_tile_capacity)
    return dist.reshape(-1)[slot], overflow


def depth_raster_with_overflow(
    scene: Scene,
    position: jax.Array,
    heading: jax.Array,
    cfg: SensorConfig,
    key: jax.Array | None = None,
    noise: SensorNoise | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Depth image ``[H, W]`` in [0, 1] and the broad-phase overflow flag ``[]``.

    See :func:`depth_raster`; ``noise.depth_k`` (per env) replaces
    ``cfg.depth_noise_k``.
    """
    _, cos = _camera_local(cfg)
    # A corner ray travels depth_max / cos before its planar depth reaches depth_max.
    dist, overflow = _cast_camera(scene, position, heading, cfg)
    planar = jnp.minimum(dist * jnp.asarray(cos, jnp.float32), cfg.depth_max)
    planar = _corrupt(planar, cfg.depth_max, cfg, key)
    if key is not None:  # its own stream: the draws above stay as they were
        planar = stereo_depth_noise(planar, cfg, jax.random.fold_in(key, 3),
                                    None if noise is None else noise.depth_k)
    return (planar / cfg.depth_max).reshape(cfg.depth_height, cfg.depth_width), overflow


def depth_raster(
    scene: Scene,
    position: jax.Array,
    heading: jax.Array,
    cfg: SensorConfig,
    key: jax.Array | None = None,
) -> jax.Array:
    """Forward depth image ``[H, W]`` in [0, 1] (row 0 top, column 0 left).

    Planar depth (along the optical axis = heading) clipped at ``cfg.depth_max`` and
    divided by it: 1 means nothing within ``depth_max``.

    Args:
      scene: one scene.
      position: ``[3]`` camera position (m).
      heading: ``[3]`` horizontal unit heading.
      cfg: sensor config (static).
      key: PRNG key for noise / dropout (same ``range_noise_std`` in metres of depth
        and ``dropout_prob``; a dropped pixel reads 1), then the stereo noise and
        invalid pixels of :func:`stereo_depth_noise`; None reads exactly.
    """
    depth, _ = depth_raster_with_overflow(scene, position, heading, cfg, key)
    return depth
