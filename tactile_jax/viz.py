"""Pictures of the database (matplotlib, headless)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from .objects import catalog  # noqa: E402


def _label(name: str) -> str:
    try:
        return catalog.display_name(name)
    except KeyError:
        return name


def gallery(db, path: str | Path = "db_gallery.png", clouds: bool = False, cols: int | None = None,
            dpi: int = 110) -> Path:
    """A grid of the database objects, like the paper's Fig. 7. Returns the written path."""
    n = db.n_objects
    cols = cols or min(9, max(1, math.ceil(math.sqrt(n * 1.6))))
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(1.9 * cols, 2.0 * rows))
    light = np.array([0.4, -0.5, 0.77])
    for i, name in enumerate(db.names):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        if clouds:
            p = db.coarse_cloud(i)
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=0.4, c=p[:, 2], cmap="viridis")
            lim = np.abs(p).max()
        else:
            m = db.mesh(i)
            shade = 0.35 + 0.65 * np.clip(m.face_normals @ light, 0, 1)
            col = np.c_[0.25 * shade, 0.5 * shade, 0.85 * shade, np.ones_like(shade)]
            ax.add_collection3d(Poly3DCollection(m.triangles, facecolors=col, edgecolors="none"))
            lim = np.abs(m.vertices).max()
        ax.set_xlim(-lim, lim), ax.set_ylim(-lim, lim), ax.set_zlim(-lim, lim)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=22, azim=-60)
        ax.set_axis_off()
        ext = np.asarray(db.extents[i]).max() * 100
        ax.set_title(f"{_label(name)}\n{ext:.0f} cm", fontsize=7, pad=-2)
    fig.subplots_adjust(0, 0, 1, 0.97, 0.0, 0.12)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


PAD_TITLES = ("middle proximal", "middle distal", "left proximal", "left distal",
              "right proximal", "right distal")


def tactile_images(signal, rows: int, cols: int, path: str | Path = "tactile.png",
                   title: str | None = None, vmax: float | None = None) -> Path:
    """The six pads' tactile images side by side, like the paper's Fig. 12.

    Args:
      signal: (6, rows·cols) sensel signals (row-major: rows along the link).
    """
    sig = np.asarray(signal).reshape(6, rows, cols)
    vmax = vmax or max(float(sig.max()), 1e-9)
    fig, axes = plt.subplots(1, 6, figsize=(9, 3.4))
    for k, ax in enumerate(axes):
        im = ax.imshow(sig[k], cmap="inferno", vmin=0, vmax=vmax, origin="lower")
        ax.set_title(PAD_TITLES[k], fontsize=8)
        ax.set_xticks([]), ax.set_yticks([])
    fig.colorbar(im, ax=axes, shrink=0.8, label="signal (e / e_max)")
    if title:
        fig.suptitle(title, fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fusion_3d(contacts, free_points, mesh=None, path: str | Path = "fusion.png",
              title: str | None = None) -> Path:
    """3-D plot of the cumulative contact cloud, the free-space cloud and the true object."""
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(111, projection="3d")
    if mesh is not None:
        ax.add_collection3d(Poly3DCollection(mesh.triangles, facecolors=(0.6, 0.6, 0.7, 0.15),
                                             edgecolors="none"))
    c = np.asarray(contacts)
    f = np.asarray(free_points)
    if len(f):
        ax.scatter(f[:, 0], f[:, 1], f[:, 2], s=6, c="tab:green", alpha=0.35, label=f"free space ({len(f)})")
    if len(c):
        ax.scatter(c[:, 0], c[:, 1], c[:, 2], s=3, c="tab:red", label=f"contacts ({len(c)})")
    allp = np.concatenate([x for x in (c, f) if len(x)] or [np.zeros((1, 3))])
    mid, rad = allp.mean(0), max(np.abs(allp - allp.mean(0)).max(), 0.05)
    ax.set_xlim(mid[0] - rad, mid[0] + rad), ax.set_ylim(mid[1] - rad, mid[1] + rad)
    ax.set_zlim(mid[2] - rad, mid[2] + rad)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
