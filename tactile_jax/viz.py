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


def _save(fig, path, **savefig_kw) -> Path:
    """Write ``fig`` to ``path`` (its folder made if missing), close it, return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, **savefig_kw)
    plt.close(fig)
    return path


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
    return _save(fig, path, dpi=dpi)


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
    return _save(fig, path, dpi=120)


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
    return _save(fig, path, dpi=120)


def experiment_figure(summary: dict, path: str | Path = "figure.png") -> Path:
    """Recognition rate (left) and average pose error with 95 % intervals (right) against the
    exploration step, one line per variant and object: the layout of the paper's Figs. 13-18.

    Args:
      summary: the dict of :func:`tactile_jax.experiment.summarise` (``summary.json``).
    """
    groups = [g for g in summary["groups"] if g["object"] != "all" or len(summary["groups"]) == 1]
    n_var = len({g["variant"] for g in groups})
    fig, (ax_r, ax_e) = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, g in enumerate(groups):
        x = np.arange(1, len(g["rate"]) + 1)
        name = _label(g["object"]) if g["object"] != "all" else "all objects"
        label = name if n_var == 1 else (f"{g['variant']}" if len({h['object'] for h in groups}) == 1
                                         else f"{g['variant']} · {name}")
        line, = ax_r.plot(x, 100 * np.asarray(g["rate"]), marker="o", ms=3, label=label)
        ax_r.fill_between(x, 100 * np.asarray(g["rate_lo"]), 100 * np.asarray(g["rate_hi"]),
                          color=line.get_color(), alpha=0.12)
        n = np.asarray(g["pose_error_n"])
        ok = n > 0
        # the symmetry-aware ADD-S with its 95 % interval (a sphere found to a millimetre is not
        # "lost" at the 4 cm cap), and §6.1.3's error dashed; summaries written before ADD-S had
        # an interval plot §6.1.3's with its interval
        key = "adds" if "adds_lo" in g else "pose_error"
        mean = np.asarray(g[f"{key}_mm"]) / 10.0           # cm, as the paper
        lo, hi = np.asarray(g[f"{key}_lo"]) / 10.0, np.asarray(g[f"{key}_hi"]) / 10.0
        ax_e.errorbar(x[ok] + 0.08 * (k - len(groups) / 2), mean[ok],
                      yerr=[np.maximum(mean - lo, 0)[ok], np.maximum(hi - mean, 0)[ok]],
                      color=line.get_color(), marker="o", ms=3, capsize=2, lw=1, label=label)
        other = "pose_error_mm" if key == "adds" else "adds_mm"
        if other in g:
            ax_e.plot(x[ok], np.asarray(g[other])[ok] / 10.0, color=line.get_color(), ls="--", lw=0.8)
    ax_r.set_xlabel("exploration step")
    ax_r.set_ylabel("recognition rate (%)")
    ax_r.set_ylim(-2, 102)
    ax_e.set_xlabel("exploration step")
    adds_first = any("adds_lo" in g for g in groups)
    ax_e.set_ylabel("average pose error, ADD-S (cm)" if adds_first else "average pose error (cm)")
    ax_e.set_ylim(bottom=0)
    ax_e.set_title("solid: ADD-S (symmetry-aware) with 95 % CI; dashed: §6.1.3 error" if adds_first
                   else "solid: §6.1.3 error with 95 % CI; dashed: ADD-S", fontsize=7)
    from matplotlib.ticker import MaxNLocator
    for ax in (ax_r, ax_e):
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_r.legend(fontsize=7, loc="lower right")
    title = summary.get("title") or summary.get("name", "")
    runs = max((g["runs"] for g in groups if g["object"] != "all"), default=0)
    fig.suptitle(f"{title}\n{summary.get('db', '')} database, {summary.get('profile', '')} profile, "
                 f"{runs} runs per object", fontsize=9)
    fig.tight_layout()
    return _save(fig, path, dpi=120)


def variants_figure(summary: dict, path: str | Path = "variants.png") -> Path:
    """Settings side by side (``experiment=active``'s strategies, or any experiment of several
    variants): the recognition rate over all objects per variant with its 95 % interval and the
    0.9 line, each labelled with the step it first reaches 0.9 (left), and the median wall time
    per run-step (right)."""
    variants = list(dict.fromkeys(g["variant"] for g in summary["groups"]))
    pooled = {}
    for g in summary["groups"]:      # the "all" group, or the only object's where there is one
        if g["object"] == "all" or g["variant"] not in pooled:
            pooled[g["variant"]] = g
    fig, (ax_r, ax_t) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [2.2, 1]})
    colours = []
    for v in variants:
        g = pooled[v]
        x = np.arange(1, len(g["rate"]) + 1)
        reach = g.get("steps_to_90")
        label = f"{v} (0.9 at step {reach})" if reach else f"{v} (0.9 not reached)"
        line, = ax_r.plot(x, 100 * np.asarray(g["rate"]), marker="o", ms=3, label=label)
        ax_r.fill_between(x, 100 * np.asarray(g["rate_lo"]), 100 * np.asarray(g["rate_hi"]),
                          color=line.get_color(), alpha=0.12)
        colours.append(line.get_color())
    ax_r.axhline(90, color="0.4", lw=0.8, ls=":")
    ax_r.set_xlabel("exploration step")
    ax_r.set_ylabel("recognition rate, all objects (%)")
    ax_r.set_ylim(-2, 102)
    ax_r.grid(alpha=0.3)
    from matplotlib.ticker import MaxNLocator
    ax_r.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_r.legend(fontsize=7, loc="lower right")
    sec = [pooled[v].get("sec_per_run_step") or pooled[v].get("sec_per_run_step_incl_compile") or 0.0
           for v in variants]
    ax_t.bar(range(len(variants)), sec, color=colours)
    ax_t.set_xticks(range(len(variants)), variants, fontsize=7, rotation=20)
    ax_t.set_ylabel("s per run-step (median)")
    ax_t.grid(alpha=0.3, axis="y")
    title = summary.get("title") or summary.get("name", "")
    runs = max((g["runs"] for g in summary["groups"] if g["object"] != "all"), default=0)
    fig.suptitle(f"{title}\n{summary.get('db', '')} database, {summary.get('profile', '')} profile, "
                 f"{runs} runs per object", fontsize=9)
    fig.tight_layout()
    return _save(fig, path, dpi=120)


def descriptiveness_figure(result, path: str | Path = "figure.png") -> Path:
    """Fig. A1: one heat map per descriptor of the pairwise distances between the 19 shapes,
    each scaled by its largest distance (yellow: indistinguishable, red: far apart)."""
    names = list(result.distances)
    fig, axes = plt.subplots(1, len(names), figsize=(5.6 * len(names), 5.6), constrained_layout=True)
    for ax, name in zip(np.atleast_1d(axes), names):
        d = np.asarray(result.distances[name])
        im = ax.imshow(d / max(d.max(), 1e-12), cmap="YlOrRd", vmin=0, vmax=1)
        ax.set_title(name, fontsize=10)
        ax.set_xticks(range(len(result.labels)))
        ax.set_yticks(range(len(result.labels)))
        ax.set_xticklabels(result.labels, rotation=90, fontsize=6)
        ax.set_yticklabels(result.labels, fontsize=6)
    fig.colorbar(im, ax=axes, shrink=0.6, label="distance / largest distance")
    fig.suptitle("Discriminative characteristics of the descriptors (Fig. A1)", fontsize=10)
    return _save(fig, path, dpi=130, bbox_inches="tight")


def parts_figure(summary: dict, path: str | Path = "parts_figure.png") -> Path:
    """Fig. 19's layout: part recognition rate (a correct part in the top five of the largest
    region, with the Wilson band) and the average share of the part explored, per step."""
    groups = [g for g in summary["groups"] if "part_rate" in g and (g["object"] != "all" or len(summary["groups"]) == 1)]
    fig, (ax_r, ax_x) = plt.subplots(1, 2, figsize=(10, 3.8))
    for g in groups:
        x = np.arange(1, len(g["part_rate"]) + 1)
        label = _label(g["object"]) if g["object"] != "all" else "all objects"
        line, = ax_r.plot(x, 100 * np.asarray(g["part_rate"]), marker="o", ms=3, label=label)
        ax_r.fill_between(x, 100 * np.asarray(g["part_rate_lo"]), 100 * np.asarray(g["part_rate_hi"]),
                          color=line.get_color(), alpha=0.12)
        ax_x.plot(x, 100 * np.asarray(g["explored"]), marker="o", ms=3, color=line.get_color(), label=label)
        ax_x.fill_between(x, 100 * np.asarray(g["explored_lo"]), 100 * np.asarray(g["explored_hi"]),
                          color=line.get_color(), alpha=0.12)
    ax_r.set_ylabel("part recognition rate, top 5 (%)")
    ax_x.set_ylabel("part surface explored (%)")
    for ax in (ax_r, ax_x):
        ax.set_xlabel("exploration step")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    ax_r.legend(fontsize=7, loc="lower right")
    fig.suptitle((summary.get("title") or summary.get("name", "")) + " (parts)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path, dpi=150)


def confusion_figure(summary: dict, path: str | Path = "confusion.png") -> Path:
    """The confusion matrices of ``summary["confusion"]`` (one panel per variant, the last step):
    the share of each true object's runs (rows) given each answer (columns), counts written in."""
    conf = summary.get("confusion") or []
    fig, axes = plt.subplots(1, max(len(conf), 1), figsize=(4.5 * max(len(conf), 1) + 1, 3.6), squeeze=False)
    for ax, c in zip(axes[0], conf):
        counts = np.asarray(c["counts"], float)
        cols = [j for j in range(counts.shape[1]) if counts[:, j].any()] or [counts.shape[1] - 1]
        share = counts[:, cols] / np.maximum(counts.sum(1, keepdims=True), 1)
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
        for i in range(share.shape[0]):
            for j in range(share.shape[1]):
                if counts[i, cols[j]]:
                    ax.text(j, i, int(counts[i, cols[j]]), ha="center", va="center", fontsize=7,
                            color="white" if share[i, j] > 0.6 else "black")
        ax.set_xticks(range(len(cols)), [_label(c["answers"][j]) if c["answers"][j] != "no answer" else "none"
                                         for j in cols], rotation=45, ha="right", fontsize=7)
        ax.set_yticks(range(len(c["objects"])), [_label(n) for n in c["objects"]], fontsize=7)
        ax.set_xlabel("answer"), ax.set_ylabel("true object")
        ax.set_title(f"{c['variant']}, step {c['step']}", fontsize=8)
    title = summary.get("title") or summary.get("name", "")
    fig.suptitle(f"{title}: confusion at the last step", fontsize=9)
    fig.tight_layout()
    return _save(fig, path, dpi=120)
