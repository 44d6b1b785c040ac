"""Figures of the maier2011 stages (matplotlib is used here only).

:func:`plot_stages` draws the thesis-style panels of one estimate, all in the
normalised coronal plane seen from the front (the subject's left on the
right of each panel): the projected points (thesis Fig. 32), the SOM lattice
(Fig. 33), the alpha hull with kept and pruned nodes (Fig. 35), the medial
axis split into body parts (Fig. 39) and the labelled markers (Fig. 40).
"""

from __future__ import annotations

import numpy as np

from .markers import FLAG_INFERRED, MARKER_NAMES

#: Panel titles, in order.
PANELS = (
    "projected points (Fig. 32)",
    "SOM lattice (Fig. 33)",
    "alpha hull, pruning (Fig. 35)",
    "medial axis (Fig. 39)",
    "markers (Fig. 40)",
)
#: At most this many points are drawn per panel (a scan has ~250 k).
MAX_PLOT_POINTS = 20_000
_PART_COLOURS = {
    "head": "tab:purple",
    "left_arm": "tab:blue",
    "right_arm": "tab:cyan",
    "left_leg": "tab:green",
    "right_leg": "tab:olive",
    "torso": "0.35",
}


def plot_stages(stages, *, truth=None, path=None):
    """Draw the stages of a maier2011 estimate.

    Parameters
    ----------
    stages : geomark.pipeline.Stages
        From ``estimate_markers(..., return_stages=True)``.
    truth : MarkerSet, optional
        Truth markers in the scan's own frame and units, drawn beside the
        estimate in the last panel.
    path : str or os.PathLike, optional
        Write the figure there (PNG, PDF, ... by suffix).

    Returns
    -------
    matplotlib.figure.Figure
    """
    # a bare Figure (no pyplot) renders with Agg and never opens a window
    from matplotlib.figure import Figure

    from .project import to_normalised

    fig = Figure(figsize=(3.2 * len(PANELS), 7.0), layout="constrained")
    axes = fig.subplots(1, len(PANELS), sharex=True, sharey=True)
    points = stages.points2d
    step = max(1, len(points) // MAX_PLOT_POINTS)
    shown = points[::step]
    for ax, title in zip(axes, PANELS):
        ax.scatter(shown[:, 1], shown[:, 0], s=0.3, c="0.75", linewidths=0, rasterized=True)
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.set_xlabel("lateral (+ subject's left)")
    axes[0].set_ylabel("normalised height")

    segmentation = stages.segmentation
    nodes, links = segmentation.centres, segmentation.links
    node_keep, link_keep = segmentation.centre_keep, segmentation.link_keep
    for a, b in links:
        axes[1].plot(nodes[[a, b], 1], nodes[[a, b], 0], "-", c="tab:red", lw=1)
    axes[1].plot(nodes[:, 1], nodes[:, 0], "o", c="tab:red", ms=4)

    _draw_hull(axes[2], stages.hull.polygon)
    for (a, b), keep in zip(links, link_keep):
        axes[2].plot(
            nodes[[a, b], 1],
            nodes[[a, b], 0],
            "-" if keep else ":",
            c="tab:red" if keep else "0.5",
            lw=1,
        )
    axes[2].plot(nodes[node_keep, 1], nodes[node_keep, 0], "o", c="tab:red", ms=4, label="kept")
    axes[2].plot(nodes[~node_keep, 1], nodes[~node_keep, 0], "x", c="k", ms=5, label="pruned")
    axes[2].legend(loc="upper left", fontsize="small", framealpha=0.8)

    _draw_hull(axes[3], stages.hull.polygon, lw=0.6)
    graph, labels = stages.skeleton, stages.parts["labels"]
    skeleton_nodes = np.asarray(graph.nodes)
    for a, b in np.asarray(graph.edges):
        part = labels[a] if labels[a] == labels[b] else "torso"
        axes[3].plot(
            skeleton_nodes[[a, b], 1], skeleton_nodes[[a, b], 0], "-", c=_PART_COLOURS[part], lw=1.5
        )
    for part, colour in _PART_COLOURS.items():
        axes[3].plot([], [], "-", c=colour, label=part.replace("_", " "))
    axes[3].legend(loc="upper left", fontsize="x-small", framealpha=0.8)

    _draw_markers(axes[4], stages.markers2d, stages.flags)
    if truth is not None:
        true2d = to_normalised(stages.prepared.frame.to_caesar(truth.to_array()), stages.frame)
        axes[4].plot(true2d[:, 1], true2d[:, 0], "+", c="tab:green", ms=9, mew=1.5, label="truth")
        axes[4].legend(loc="upper left", fontsize="small", framealpha=0.8)
    fig.suptitle(_summary(stages, truth))
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def _summary(stages, truth):
    """One line: scan, points, time and, with a truth, the marker errors."""
    from .evaluate import marker_errors

    markers = stages.markers
    line = (
        f"{markers.method} {markers.scan or 'scan'}: {len(stages.points2d)} points, "
        f"{markers.seconds:.2f} s"
    )
    inferred = sum(FLAG_INFERRED in markers.flags[name] for name in MARKER_NAMES)
    if inferred:
        line += f", {inferred} markers inferred"
    if truth is not None:
        errors = marker_errors(markers, truth)
        line += (
            f"; error vs truth: mean {np.nanmean(errors):.1f} mm, max {np.nanmax(errors):.1f} mm"
        )
    return line


def _draw_hull(ax, hull, *, lw=1.0):
    from .shape.hull import hull_parts

    for polygon in hull_parts(hull):
        for ring in (polygon.exterior, *polygon.interiors):
            xy = np.asarray(ring.coords)
            ax.plot(xy[:, 1], xy[:, 0], "-", c="tab:blue", lw=lw)


def _draw_markers(ax, markers2d, flags):
    inferred = np.array([FLAG_INFERRED in flags[name] for name in MARKER_NAMES])
    ax.plot(
        markers2d[~inferred, 1], markers2d[~inferred, 0], "o", c="tab:red", ms=5, label="estimated"
    )
    if inferred.any():
        ax.plot(
            markers2d[inferred, 1],
            markers2d[inferred, 0],
            "o",
            mfc="none",
            c="tab:red",
            ms=6,
            label="inferred",
        )
    for name, (height, lateral) in zip(MARKER_NAMES, markers2d):
        ax.annotate(
            name.replace("_", " "),
            (lateral, height),
            fontsize=6,
            xytext=(3, 2),
            textcoords="offset points",
        )
    ax.legend(loc="upper left", fontsize="small", framealpha=0.8)


def plot_error_histograms(errors, *, title="", path=None):
    """Histograms of each marker's error over many scans, thesis Table 9 in pictures.

    Parameters
    ----------
    errors : (k, 13) float
        mm, :data:`~geomark.markers.MARKER_NAMES` order (nan: left out).
    title : str
    path : str or os.PathLike, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    errors = np.asarray(errors, dtype=np.float64).reshape(-1, len(MARKER_NAMES))
    fig = Figure(figsize=(14.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 5).ravel()
    finite = errors[np.isfinite(errors)]
    top = float(np.percentile(finite, 99)) if finite.size else 1.0
    bins = np.linspace(0.0, max(top, 1.0), 30)
    for ax, name, column in zip(axes, MARKER_NAMES, errors.T):
        column = column[np.isfinite(column)]
        ax.hist(np.minimum(column, bins[-1]), bins=bins, color="tab:blue")
        if column.size:
            ax.axvline(np.mean(column), c="k", lw=1)
        ax.set_title(f"{name.replace('_', ' ')}: mean {np.mean(column):.1f} mm", fontsize=9)
    for ax in axes[len(MARKER_NAMES) :]:
        ax.axis("off")
    axes[10].set_xlabel("3-D error (mm)")
    fig.suptitle(title)
    if path is not None:
        fig.savefig(path, dpi=90)
    return fig


def plot_mahalanobis(distances, *, dims=3, title="", path=None):
    """Histograms of Mahalanobis distances per marker with 1σ/2σ/3σ bounds (thesis Figs. 56–57).

    Parameters
    ----------
    distances : (r, 13) float
        Distances (of Monte-Carlo runs to their mean, or to truth), pooled
        over subjects; nan where a marker's runs had no covariance.
    dims : int
        Dimension of the distribution the distances were measured in.
    title : str
    path : str or os.PathLike, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    from .stats import sigma_bounds

    distances = np.asarray(distances, dtype=np.float64).reshape(-1, len(MARKER_NAMES))
    bounds = sigma_bounds(dims)
    fig = Figure(figsize=(14.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 5).ravel()
    for ax, name, column in zip(axes, MARKER_NAMES, distances.T):
        column = column[np.isfinite(column)]
        ax.hist(column, bins=30, color="tab:orange")
        for k, bound in enumerate(bounds, start=1):
            ax.axvline(bound, c="k", lw=0.8, ls=("-", "--", ":")[k - 1])
        ax.set_title(name.replace("_", " "), fontsize=9)
    for ax in axes[len(MARKER_NAMES) :]:
        ax.axis("off")
    axes[10].set_xlabel("Mahalanobis distance (lines: 1σ, 2σ, 3σ)")
    fig.suptitle(title)
    if path is not None:
        fig.savefig(path, dpi=90)
    return fig
