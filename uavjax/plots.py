"""The paper's pictures as PNG: the scene (fig. 6), ma-reward curves (fig. 7) and
trajectories (fig. 8).

Pure plotting helpers on NumPy arrays (matplotlib's Agg backend, no display). Every PNG
is written to a temporary file in the target directory and renamed into place, so a
reader never sees a half-written picture.

* :func:`draw_top`, :func:`draw_3d`: a scene into a matplotlib axis; :func:`plot_scene`:
  its top-down map and 3-D view with the start and sample targets
  (``python -m uavjax.plot_scene``).
* :func:`plot_reward_curves`: ma-reward against episodes, several models on one axis.
* :func:`plot_trajectories`: a top-down and a 3-D panel of evaluation trajectories over
  the scene, each coloured by its outcome, with the start and the targets marked.
* :func:`plot_worlds`: worlds of several UAVs (``env.num_uavs > 1``) top-down, one
  panel a world, one colour per UAV, with starts, targets and collisions marked.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import jax  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from uavjax.evaluation import OUTCOMES  # noqa: E402
from uavjax.scenes import Scene, SceneConfig, make_scene_fn, sample_target  # noqa: E402

#: Colour and legend label of each outcome, in the order of ``evaluation.OUTCOMES``.
OUTCOME_STYLE = {
    "success": ("tab:green", "success"),
    "collision": ("tab:red", "collision"),
    "out_of_range": ("tab:purple", "out of range"),
    "timeout": ("tab:orange", "time-out"),
}


def _np_scene(scene: Scene) -> dict[str, np.ndarray]:
    s = jax.device_get(scene)
    b, c = np.asarray(s.box_valid), np.asarray(s.cyl_valid)
    return {
        "box_center": np.asarray(s.box_center)[b],
        "box_half": np.asarray(s.box_half)[b],
        "cyl_center": np.asarray(s.cyl_center)[c],
        "cyl_radius": np.asarray(s.cyl_radius)[c],
        "cyl_height": np.asarray(s.cyl_height)[c],
        "box_yaw": (np.zeros(int(b.sum())) if s.box_yaw is None
                    else np.asarray(s.box_yaw)[b]),
        "cyl_base": (np.zeros(int(c.sum())) if s.cyl_base is None
                     else np.asarray(s.cyl_base)[c]),
        "arena_half": float(s.arena_half),
        "ceiling": float(s.ceiling),
        "start": np.asarray(s.start),
    }


def draw_top(ax, scene: Scene, *, cmap: str = "viridis", vmax: float | None = None):
    """Draws the top-down map of ``scene`` into ``ax``; returns the colour mappable."""
    s = _np_scene(scene)
    heights = np.concatenate([2 * s["box_half"][:, 2], s["cyl_height"]])
    vmax = vmax or (float(heights.max()) if heights.size else 1.0)
    norm = matplotlib.colors.Normalize(0.0, vmax)
    cm = matplotlib.colormaps[cmap]
    rects = [
        Rectangle(tuple(c[:2] - _turn(h[:2], y)), 2 * h[0], 2 * h[1],
                  angle=float(np.degrees(y)))
        for c, h, y in zip(s["box_center"], s["box_half"], s["box_yaw"], strict=True)
    ]
    boxes = PatchCollection(
        rects,
        facecolors=cm(norm(2 * s["box_half"][:, 2])),
        edgecolors="k",
        linewidths=0.2,
    )
    ax.add_collection(boxes)
    circles = [
        Circle(tuple(c), r)
        for c, r in zip(s["cyl_center"], s["cyl_radius"], strict=True)
    ]
    trees = PatchCollection(
        circles,
        facecolors=cm(norm(s["cyl_height"])),
        edgecolors="darkgreen",
        linewidths=0.3,
    )
    ax.add_collection(trees)
    a = s["arena_half"]
    ax.set_xlim(-a, a)
    ax.set_ylim(-a, a)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    return matplotlib.cm.ScalarMappable(norm=norm, cmap=cm)


def _turn(v: np.ndarray, yaw: float) -> np.ndarray:
    """``v [2]`` rotated by ``yaw`` (rad): a box's corner offset in the world frame."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _box_faces(center: np.ndarray, half: np.ndarray, yaw: float) -> list[np.ndarray]:
    """The six faces ``[4, 3]`` of a yawed box, for a ``Poly3DCollection``."""
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    ring = np.array([_turn(sg * half[:2], yaw) for sg in signs]) + center[:2]
    lo = np.c_[ring, np.full(4, center[2] - half[2])]
    hi = np.c_[ring, np.full(4, center[2] + half[2])]
    sides = [np.array([lo[i], lo[(i + 1) % 4], hi[(i + 1) % 4], hi[i]]) for i in range(4)]
    return [lo, hi, *sides]


def draw_3d(ax, scene: Scene, *, cmap: str = "viridis", vmax: float | None = None):
    """Draws a 3-D view: boxes as bars, trees as vertical strokes scaled by radius."""
    s = _np_scene(scene)
    heights = np.concatenate([2 * s["box_half"][:, 2], s["cyl_height"]])
    vmax = vmax or (float(heights.max()) if heights.size else 1.0)
    cm = matplotlib.colormaps[cmap]
    turned = s["box_yaw"] != 0
    if np.any(~turned):
        lo = (s["box_center"] - s["box_half"])[~turned]
        size = 2 * s["box_half"][~turned]
        ax.bar3d(
            lo[:, 0],
            lo[:, 1],
            lo[:, 2],
            size[:, 0],
            size[:, 1],
            size[:, 2],
            color=cm(size[:, 2] / vmax),
            shade=True,
            linewidth=0,
        )
    if np.any(turned):
        faces, colours = [], []
        for c, h, y in zip(s["box_center"][turned], s["box_half"][turned],
                           s["box_yaw"][turned], strict=True):
            faces += _box_faces(c, h, y)
            colours += [cm(2 * h[2] / vmax)] * 6
        ax.add_collection3d(Poly3DCollection(faces, facecolors=colours, linewidths=0))
    if len(s["cyl_center"]):
        segs = [
            [(x, y, b), (x, y, b + h)]
            for (x, y), h, b in zip(s["cyl_center"], s["cyl_height"], s["cyl_base"],
                                    strict=True)
        ]
        ax.add_collection3d(
            Line3DCollection(
                segs,
                colors=cm(s["cyl_height"] / vmax),
                linewidths=0.6 * s["cyl_radius"],
            )
        )
    a = s["arena_half"]
    ax.set_xlim(-a, a)
    ax.set_ylim(-a, a)
    ax.set_zlim(0, s["ceiling"])
    ax.set_box_aspect((1, 1, 0.35))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def plot_scene(scene_cfg: SceneConfig, out: str | Path, *, scene_key: jax.Array,
               target_key: jax.Array, num_targets: int = 40, dpi: int = 120) -> Path:
    """Fig. 6: the top-down map and a 3-D view of the scene ``scene_cfg`` builds from
    ``scene_key``, with the start and ``num_targets`` targets drawn from ``target_key``;
    written to ``out`` (PNG, atomically)."""
    scene = jax.jit(make_scene_fn(scene_cfg))(scene_key)
    targets = np.asarray(jax.jit(jax.vmap(sample_target, (None, 0)))(
        scene, jax.random.split(target_key, num_targets)))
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
    return save_figure(fig, out, dpi=dpi)


def stack_pngs(paths: Sequence[str | Path], out: str | Path, title: str) -> Path:
    """Fig. 8 of several models: their trajectory pictures one above the other, in one
    PNG (missing ones left out; none: a placeholder)."""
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


def save_figure(fig, out_png: str | Path, dpi: int = 120) -> Path:
    """Saves ``fig`` to ``out_png`` through a temporary file and a rename; closes it."""
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp-{uuid.uuid4().hex[:8]}.png")
    try:
        fig.savefig(tmp, dpi=dpi)
        tmp.replace(out)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return out


def plot_reward_curves(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray] | list[tuple[np.ndarray, np.ndarray]]],
    out_png: str | Path,
    title: str = "ma-reward",
    *,
    dpi: int = 120,
) -> Path:
    """Plots ma-reward against episodes for several models on one axis (paper fig. 7).

    Args:
      curves: ``{label: (episodes [E], ma_reward [E])}``, or ``{label: [(episodes,
        ma_reward), …]}`` with one curve per seed: their mean up to the shortest run is
        drawn, with the seeds' range shaded. An empty curve is skipped.
      out_png: the PNG path (its directory is created).
      title: the figure title.
      dpi: resolution.

    Returns:
      The path written.

    Raises:
      ValueError: a curve's episodes and ma_reward differ in shape.
    """
    fig, ax = plt.subplots(figsize=(8, 5))
    drawn = 0
    for label, runs in curves.items():
        seeds = []
        for episodes, ma in (runs if isinstance(runs, list) else [runs]):
            episodes, ma = np.asarray(episodes, float), np.asarray(ma, float)
            if episodes.shape != ma.shape:
                plt.close(fig)
                raise ValueError(
                    f"curve {label!r}: episodes {episodes.shape} and ma_reward "
                    f"{ma.shape} differ in shape"
                )
            if episodes.size:
                seeds.append((episodes, ma))
        if not seeds:
            continue
        n = min(len(ma) for _, ma in seeds)
        ys = np.stack([ma[:n] for _, ma in seeds])
        x = seeds[0][0][:n]
        name = label if len(seeds) == 1 else f"{label} (mean of {len(seeds)} seeds)"
        (line,) = ax.plot(x, ys.mean(axis=0), lw=1.5, label=name)
        if len(seeds) > 1:
            ax.fill_between(x, ys.min(axis=0), ys.max(axis=0), color=line.get_color(),
                            alpha=0.2, lw=0)
        drawn += 1
    if drawn == 0:
        ax.text(0.5, 0.5, "no finished episodes", ha="center", va="center",
                transform=ax.transAxes, color="grey")
    ax.set_xlabel("episodes")
    ax.set_ylabel("ma-reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(loc="best", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out_png, dpi)


def episode_lengths(positions: np.ndarray) -> np.ndarray:
    """Steps each trajectory moves before it freezes: ``[T+1, trials, 3] -> [trials]``.

    A rollout keeps an ended episode's last position, so the length is the index of the
    last step at which the position still changed.
    """
    positions = np.asarray(positions)
    moved = np.any(positions[1:] != positions[:-1], axis=-1)  # [T, trials]
    t = moved.shape[0]
    last = t - np.argmax(moved[::-1], axis=0)  # 1 + index of the last move
    return np.where(moved.any(axis=0), last, 0)


def _max_height(scene: Scene) -> float:
    """Height of the tallest valid obstacle (1 m for an empty scene)."""
    bh = np.asarray(scene.box_half)[np.asarray(scene.box_valid), 2] * 2
    ch = np.asarray(scene.cyl_height)[np.asarray(scene.cyl_valid)]
    heights = np.concatenate([bh, ch])
    return float(heights.max()) if heights.size and heights.max() > 0 else 1.0


def _crop(scene: Scene, xs: tuple[float, float], ys: tuple[float, float]) -> Scene:
    """``scene`` with only the obstacles that overlap the rectangle ``xs × ys`` valid."""
    bc, bh = np.asarray(scene.box_center), np.asarray(scene.box_half)
    box_in = (
        (bc[:, 0] + bh[:, 0] >= xs[0])
        & (bc[:, 0] - bh[:, 0] <= xs[1])
        & (bc[:, 1] + bh[:, 1] >= ys[0])
        & (bc[:, 1] - bh[:, 1] <= ys[1])
    )
    cc, cr = np.asarray(scene.cyl_center), np.asarray(scene.cyl_radius)
    cyl_in = (
        (cc[:, 0] + cr >= xs[0])
        & (cc[:, 0] - cr <= xs[1])
        & (cc[:, 1] + cr >= ys[0])
        & (cc[:, 1] - cr <= ys[1])
    )
    return scene.replace(
        box_valid=np.asarray(scene.box_valid) & box_in,
        cyl_valid=np.asarray(scene.cyl_valid) & cyl_in,
    )


def _view_box(start, targets, positions, lengths, idx, arena_half):
    """A square ``((x0, x1), (y0, y1))`` around the start, targets and flown paths."""
    pts = [start[None, :2]]
    for i in idx:
        pts += [targets[i, None, :2], positions[: lengths[i] + 1, i, :2]]
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = 0.55 * max(float(np.max(hi - lo)), 40.0)
    mid = 0.5 * (lo + hi)
    return tuple(
        (max(mid[k] - half, -arena_half), min(mid[k] + half, arena_half))
        for k in (0, 1)
    )


def plot_trajectories(
    scene: Scene,
    positions: np.ndarray,
    outcome: np.ndarray,
    targets: np.ndarray,
    out_png: str | Path,
    title: str = "trajectories",
    *,
    steps: np.ndarray | None = None,
    max_trials: int = 30,
    dpi: int = 120,
) -> Path:
    """Plots evaluation trajectories top-down and in 3-D over the scene (paper fig. 8).

    Args:
      scene: the (shared) scene the trials flew in.
      positions: ``[T+1, trials, 3]`` positions, frozen after each episode ends.
      outcome: ``[trials]`` indices into ``evaluation.OUTCOMES``.
      targets: ``[trials, 3]`` targets.
      out_png: the PNG path (its directory is created).
      title: the figure title.
      steps: ``[trials]`` episode lengths; by default where each position stops changing.
      max_trials: draw at most the first this many trials.
      dpi: resolution.

    Returns:
      The path written.
    """
    positions = np.asarray(positions, float)
    outcome = np.asarray(outcome, int)
    targets = np.asarray(targets, float)
    if positions.ndim != 3 or positions.shape[-1] != 3:
        raise ValueError(f"positions: expected [T+1, trials, 3], got {positions.shape}")
    trials = positions.shape[1]
    if outcome.shape != (trials,) or targets.shape != (trials, 3):
        raise ValueError(
            f"outcome {outcome.shape} / targets {targets.shape} do not match "
            f"{trials} trials"
        )
    lengths = episode_lengths(positions) if steps is None else np.asarray(steps, int)
    lengths = np.clip(lengths, 0, positions.shape[0] - 1)
    idx = list(range(min(trials, max(max_trials, 0))))
    start = np.asarray(scene.start, float)
    (x0, x1), (y0, y1) = _view_box(
        start, targets, positions, lengths, idx, float(scene.arena_half)
    )
    vmax = 1.6 * _max_height(scene)  # keep the tallest obstacles mid-grey

    fig = plt.figure(figsize=(15, 6.5))
    ax_top = fig.add_subplot(1, 2, 1)
    ax_3d = fig.add_subplot(1, 2, 2, projection="3d")
    draw_top(ax_top, scene, cmap="Greys", vmax=vmax)
    # 3-D axes do not clip artists at their limits, so crop the scene to the view.
    draw_3d(ax_3d, _crop(scene, (x0, x1), (y0, y1)), cmap="Greys", vmax=vmax)
    # Faint obstacles, and paths drawn over them rather than depth-sorted behind them.
    for coll in ax_3d.collections:
        coll.set_alpha(0.18)
    ax_3d.computed_zorder = False
    counts = dict.fromkeys(OUTCOMES, 0)
    for i in idx:
        name = OUTCOMES[outcome[i]] if 0 <= outcome[i] < len(OUTCOMES) else "timeout"
        counts[name] += 1
        colour = OUTCOME_STYLE[name][0]
        path = positions[: lengths[i] + 1, i]
        ax_top.plot(path[:, 0], path[:, 1], color=colour, lw=1.2, zorder=3)
        ax_3d.plot(path[:, 0], path[:, 1], path[:, 2], color=colour, lw=1.4, zorder=5)
        if name != "success":
            end = path[-1]
            ax_top.scatter([end[0]], [end[1]], color=colour, marker="o", s=14, zorder=4)
    if idx:
        tg = targets[idx]
        ax_top.scatter(tg[:, 0], tg[:, 1], c="k", marker="x", s=30, zorder=5)
        ax_3d.scatter(tg[:, 0], tg[:, 1], tg[:, 2], c="k", marker="x", s=20, zorder=6)
    ax_top.scatter(
        [start[0]], [start[1]], c="gold", marker="*", s=220, edgecolors="k", zorder=6
    )
    ax_3d.scatter(
        [start[0]],
        [start[1]],
        [start[2]],
        c="gold",
        marker="*",
        s=150,
        edgecolors="k",
        zorder=7,
    )
    for ax in (ax_top, ax_3d):
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)

    handles = [
        Line2D(
            [],
            [],
            color=OUTCOME_STYLE[n][0],
            lw=2,
            label=f"{OUTCOME_STYLE[n][1]} ({counts[n]})",
        )
        for n in OUTCOMES
    ] + [
        Line2D(
            [],
            [],
            color="gold",
            marker="*",
            ls="",
            ms=12,
            markeredgecolor="k",
            label="start",
        ),
        Line2D([], [], color="k", marker="x", ls="", ms=7, label="target"),
    ]
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=len(handles),
        fontsize=9,
        frameon=False,
    )
    ax_top.set_title(f"top-down ({len(idx)} of {trials} trials)")
    ax_3d.view_init(elev=30, azim=-60)
    ax_3d.set_title("3-D view")
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return save_figure(fig, out_png, dpi)


#: Worlds :func:`plot_worlds` draws at most (a 2 × 2 grid).
MAX_WORLDS = 4


def _draw_world(ax, scene: Scene, positions: np.ndarray, targets: np.ndarray,
                outcome: np.ndarray, uav: np.ndarray, lengths: np.ndarray) -> None:
    """One world's M UAVs into ``ax`` (top-down), each in its own colour: its path
    (a line labelled ``UAV i``), start (circle, its index beside it), target (cross)
    and end (a square for a collision, a triangle otherwise; a red ring when the
    collision was with another UAV). ``positions [T+1, M, 3]``, ``targets [M, 3]``, ``outcome``, ``uav``,
    ``lengths``: ``[M]``."""
    m = positions.shape[1]
    (x0, x1), (y0, y1) = _view_box(positions[0, 0], targets, positions, lengths,
                                   range(m), float(scene.arena_half))
    draw_top(ax, scene, cmap="Greys", vmax=1.6 * _max_height(scene))
    colours = plt.get_cmap("tab20" if m > 10 else "tab10")
    for i in range(m):
        c = colours(i % colours.N)
        path = positions[: lengths[i] + 1, i]
        ax.plot(path[:, 0], path[:, 1], color=c, lw=1.3, zorder=3, label=f"UAV {i}")
        ax.scatter([path[0, 0]], [path[0, 1]], color=c, marker="o", s=30, zorder=4,
                   edgecolors="k", gid="start")
        ax.annotate(str(i), path[0, :2], xytext=(4, 4), textcoords="offset points",
                    color=c, fontsize=8, zorder=6)
        ax.scatter([targets[i, 0]], [targets[i, 1]], color=c, marker="x", s=40,
                   zorder=4, gid="target")
        name = OUTCOMES[outcome[i]] if 0 <= outcome[i] < len(OUTCOMES) else "timeout"
        ax.scatter([path[-1, 0]], [path[-1, 1]], color=c, zorder=5, s=36,
                   marker="s" if name == "collision" else "^", edgecolors="k",
                   gid="end")
        if uav[i]:
            ax.scatter([path[-1, 0]], [path[-1, 1]], s=160, facecolors="none",
                       edgecolors="red", lw=1.5, zorder=6, gid="uav_collision")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")


def plot_worlds(scene: Scene, positions: np.ndarray, targets: np.ndarray,
                outcome: np.ndarray, num_uavs: int, out_png: str | Path,
                title: str = "worlds", *, uav_collision: np.ndarray | None = None,
                steps: np.ndarray | None = None, max_worlds: int = MAX_WORLDS,
                dpi: int = 120) -> Path:
    """Top-down pictures of worlds of several UAVs (``uavjax.multi``), every UAV drawn.

    Args:
      scene: the scene every world shares.
      positions: ``[T+1, W·M, 3]`` the UAVs' positions, world major (frozen once each
        ends), as :func:`uavjax.multi.make_multi_rollout` flies them.
      targets: ``[W·M, 3]``; outcome: ``[W·M]`` indices into ``evaluation.OUTCOMES``.
      num_uavs: M, UAVs per world.
      out_png: the PNG path (its directory is created).
      title: the figure title.
      uav_collision: ``[W·M]`` bool, the collision was with another UAV (a red ring).
      steps: ``[W·M]`` episode lengths; by default where each position stops changing.
      max_worlds: draw the first this many worlds, one panel each.

    Each UAV of a world has its own colour (the same index, the same colour in every
    panel): its path, start (circle), target (cross), and where it ended (a square for
    a collision, a triangle otherwise).

    Raises:
      ValueError: shapes that do not match, or rows that are not whole worlds.
    """
    positions = np.asarray(positions, float)
    targets, outcome = np.asarray(targets, float), np.asarray(outcome, int)
    if positions.ndim != 3 or positions.shape[-1] != 3:
        raise ValueError(f"positions: expected [T+1, W*M, 3], got {positions.shape}")
    n = positions.shape[1]
    if targets.shape != (n, 3) or outcome.shape != (n,):
        raise ValueError(f"targets {targets.shape} / outcome {outcome.shape} do not "
                         f"match {n} UAVs")
    if num_uavs < 1 or n % num_uavs:
        raise ValueError(f"positions: {n} UAVs are not whole worlds of {num_uavs}")
    uav = np.zeros(n, bool) if uav_collision is None else np.asarray(uav_collision, bool)
    lengths = episode_lengths(positions) if steps is None else np.asarray(steps, int)
    lengths = np.clip(lengths, 0, positions.shape[0] - 1)
    count = max(1, min(n // num_uavs, int(max_worlds)))
    cols = 1 if count == 1 else 2
    rows = -(-count // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 7 * rows + 0.6),
                             squeeze=False)
    for w, ax in enumerate(axes.flat):
        if w >= count:
            ax.set_axis_off()
            continue
        cut = slice(w * num_uavs, (w + 1) * num_uavs)
        _draw_world(ax, scene, positions[:, cut], targets[cut], outcome[cut], uav[cut],
                    lengths[cut])
        ok = int((outcome[cut] == 0).sum())
        ax.set_title(f"world {w}: {ok} of {num_uavs} arrived, {int(uav[cut].sum())} in "
                     "UAV-UAV collisions", fontsize=10)
    handles = [
        Line2D([], [], color="grey", marker="o", ls="", ms=6, markeredgecolor="k",
               label="start"),
        Line2D([], [], color="grey", marker="x", ls="", ms=7, label="target"),
        Line2D([], [], color="grey", marker="^", ls="", ms=7, markeredgecolor="k",
               label="end (arrived, out, time-out)"),
        Line2D([], [], color="grey", marker="s", ls="", ms=7, markeredgecolor="k",
               label="collision"),
        Line2D([], [], color="none", marker="o", ls="", ms=12, markeredgecolor="red",
               label="with another UAV"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9,
               frameon=False)
    fig.suptitle(f"{title} (one colour per UAV)")
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    return save_figure(fig, out_png, dpi)
