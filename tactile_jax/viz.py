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
