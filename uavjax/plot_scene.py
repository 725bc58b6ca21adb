"""Pictures of a scene (paper fig. 6): a top-down map and a 3-D view.

``python -m uavjax.plot_scene --scene urban`` writes ``scene_urban.png`` with the obstacles
(boxes coloured by height, trees as discs), the start and a sample of random targets.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402

from uavjax.config import ConfigError  # noqa: E402
from uavjax.scenes import Scene, make_scene_fn, sample_target, scene_config  # noqa: E402


def _np_scene(scene: Scene) -> dict[str, np.ndarray]:
    s = jax.device_get(scene)
    b, c = np.asarray(s.box_valid), np.asarray(s.cyl_valid)
    return {
        "box_center": np.asarray(s.box_center)[b],
        "box_half": np.asarray(s.box_half)[b],
        "cyl_center": np.asarray(s.cyl_center)[c],
        "cyl_radius": np.asarray(s.cyl_radius)[c],
        "cyl_height": np.asarray(s.cyl_height)[c],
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
        Rectangle(tuple(c[:2] - h[:2]), 2 * h[0], 2 * h[1])
        for c, h in zip(s["box_center"], s["box_half"], strict=True)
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


def draw_3d(ax, scene: Scene, *, cmap: str = "viridis", vmax: float | None = None):
    """Draws a 3-D view: boxes as bars, trees as vertical strokes scaled by radius."""
    s = _np_scene(scene)
    heights = np.concatenate([2 * s["box_half"][:, 2], s["cyl_height"]])
    vmax = vmax or (float(heights.max()) if heights.size else 1.0)
    cm = matplotlib.colormaps[cmap]
    if len(s["box_center"]):
        lo = s["box_center"] - s["box_half"]
        size = 2 * s["box_half"]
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
    if len(s["cyl_center"]):
        segs = [
            [(x, y, 0.0), (x, y, h)]
            for (x, y), h in zip(s["cyl_center"], s["cyl_height"], strict=True)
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


def plot_scene(
    name: str, out: Path, *, seed: int = 0, num_targets: int = 40, dpi: int = 120
) -> Path:
    """Writes the PNG for preset or YAML ``name``; returns its path."""
    cfg = scene_config(name)
    k_scene, k_t = jax.random.split(jax.random.key(seed))
    scene = jax.jit(make_scene_fn(cfg))(k_scene)
    targets = np.asarray(
        jax.jit(jax.vmap(sample_target, (None, 0)))(
            scene, jax.random.split(k_t, num_targets)
        )
    )
    start = np.asarray(scene.start)
    fig = plt.figure(figsize=(15, 6.5))
    ax_top = fig.add_subplot(1, 2, 1)
    mappable = draw_top(ax_top, scene)
    ax_top.scatter(
        targets[:, 0],
        targets[:, 1],
        c="red",
        marker="x",
        s=25,
        label="targets",
        zorder=3,
    )
    ax_top.scatter(
        [start[0]],
        [start[1]],
        c="orange",
        marker="*",
        s=160,
        edgecolors="k",
        label="start",
        zorder=4,
    )
    ax_top.legend(loc="upper right", fontsize=8)
    fig.colorbar(mappable, ax=ax_top, fraction=0.04, label="obstacle height (m)")
    ax_top.set_title(f"{cfg.name}: top-down map")
    ax_3d = fig.add_subplot(1, 2, 2, projection="3d")
    draw_3d(ax_3d, scene)
    ax_3d.scatter(
        targets[:, 0], targets[:, 1], targets[:, 2], c="red", marker="x", s=15
    )
    ax_3d.scatter([start[0]], [start[1]], [start[2]], c="orange", marker="*", s=120)
    ax_3d.view_init(elev=35, azim=-60)
    ax_3d.set_title(f"{cfg.name}: 3-D view")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp.png")
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    tmp.replace(out)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m uavjax.plot_scene", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--scene", default="urban", help="preset name or YAML path")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--targets", type=int, default=40, help="targets to draw")
    parser.add_argument("--out", type=Path, help="PNG path (default scene_<name>.png)")
    args = parser.parse_args(argv)
    if args.targets < 0:
        parser.error("--targets must be >= 0")
    try:
        cfg = scene_config(args.scene)
        out = args.out or Path(f"scene_{cfg.name}.png")
        path = plot_scene(args.scene, out, seed=args.seed, num_targets=args.targets)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
