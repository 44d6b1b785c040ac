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
    stages : geomark.pipeline.Stages or geomark.pipeline.SolidStages
        From ``estimate_markers(..., return_stages=True)``; the 3-D method's
        stages are drawn by :func:`plot_solid_stages`.
    truth : MarkerSet, optional
        Truth markers in the scan's own frame and units, drawn beside the
        estimate in the last panel.
    path : str or os.PathLike, optional
        Write the figure there (PNG, PDF, ... by suffix).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .pipeline import SolidStages

    if isinstance(stages, SolidStages):
        return plot_solid_stages(stages, truth=truth, path=path)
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
        f"{markers.method} {markers.scan or 'scan'}: {len(stages.prepared.points)} points, "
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


def plot_solid_stages(stages, *, truth=None, path=None):
    """Draw the stages of an estimate of the 3-D method (``method="geomark"``).

    Four panels in the prepared scan's frame (mm, the subject's left on the
    right of the front views): the parts found in horizontal sections, from
    the front and from the side (legs as their section centres up to where
    they meet, each arm's points and centre line, trunk and head, the
    crotch the hips' height reads, where the gap between the thighs closes,
    and, from the front, the trunk's axis from the pelvis to the neck whose
    lean the shoulders are read upright from),
    then the markers from the front and from the side, with ``truth`` when
    given.

    Parameters
    ----------
    stages : geomark.pipeline.SolidStages
    truth : MarkerSet, optional
        Truth markers in the scan's own frame and units.
    path : str or os.PathLike, optional
        Write the figure there.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    from .solid.joints import arm_line, crotch_height, trunk_lean

    parts = stages.parts
    # where the gap between the thighs closes: the hips' height reads it
    crotch = crotch_height(parts, stages.prepared.points)
    lean, pelvis = trunk_lean(parts)
    fig = Figure(figsize=(13.0, 7.0), layout="constrained")
    axes = fig.subplots(1, 4, sharey=True)
    views = ((0, "front: x (+ subject's left)"), (1, "side: y (+ back)")) * 2
    titles = ("parts, front", "parts, side", "markers, front", "markers, side")
    body = stages.prepared.points[:: max(1, len(stages.prepared.points) // MAX_PLOT_POINTS)]
    true = None if truth is None else stages.prepared.frame.to_caesar(truth.to_array())
    for k, (ax, (axis, label), title) in enumerate(zip(axes, views, titles)):
        ax.set_title(title)
        ax.set_xlabel(label)
        ax.set_aspect("equal")
        if k >= 2:
            ax.scatter(body[:, axis], body[:, 2], s=0.3, c="0.8", linewidths=0, rasterized=True)
            _draw_markers3d(ax, stages.points, stages.flags, axis)
            if true is not None:
                ax.plot(true[:, axis], true[:, 2], "+", c="tab:green", ms=9, mew=1.5, label="truth")
            ax.legend(loc="upper left", fontsize="small", framealpha=0.8)
            continue
        for cloud, colour in ((parts.torso, _PART_COLOURS["torso"]), (parts.head, "tab:purple")):
            shown = cloud[:: max(1, len(cloud) // MAX_PLOT_POINTS)]
            ax.scatter(shown[:, axis], shown[:, 2], s=0.3, c=colour, alpha=0.4, linewidths=0,
                       rasterized=True)  # fmt: skip
        for side, name in ((1, "left"), (-1, "right")):
            arm, leg = parts.arms[side], parts.legs[side]
            ax.scatter(arm[:, axis], arm[:, 2], s=0.3, c=_PART_COLOURS[f"{name}_arm"],
                       linewidths=0, rasterized=True)  # fmt: skip
            followed = arm_line(parts, side, stages.prepared.points)
            if followed is not None:  # the centre line the arm's joints were read from
                ax.plot(followed.line[:, axis], followed.line[:, 2], "-", c="k", lw=1)
            ax.plot(leg[:, 1 + axis], leg[:, 0], "-", c=_PART_COLOURS[f"{name}_leg"], lw=1.5,
                    label=f"{name} leg")  # fmt: skip
        ax.axhline(parts.crotch, c="tab:orange", lw=0.8, ls=":", label="legs meet")
        if crotch is not None:
            ax.axhline(crotch, c="tab:red", lw=0.8, ls="--", label="crotch (hips)")
        ax.axhline(parts.neck, c="tab:purple", lw=0.8, ls=":", label="neck")
        if axis == 0:
            neck_x = pelvis[0] + np.tan(lean) * (parts.neck - pelvis[1])
            ax.plot([pelvis[0], neck_x], [pelvis[1], parts.neck], "-.", c="tab:brown", lw=1,
                    label=f"trunk axis (lean {np.degrees(lean):+.1f}°)")  # fmt: skip
        ax.legend(loc="upper left", fontsize="x-small", framealpha=0.8)
    axes[0].set_ylabel("height, mm")
    fig.suptitle(_summary(stages, truth))
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def _draw_markers3d(ax, points, flags, axis):
    inferred = np.array([FLAG_INFERRED in flags[name] for name in MARKER_NAMES])
    ax.plot(points[~inferred, axis], points[~inferred, 2], "o", c="tab:red", ms=5,
            label="estimated")  # fmt: skip
    if inferred.any():
        ax.plot(points[inferred, axis], points[inferred, 2], "o", mfc="none", c="tab:red", ms=6,
                label="inferred")  # fmt: skip
    if axis == 0:
        for name, point in zip(MARKER_NAMES, points):
            ax.annotate(name.replace("_", " "), (point[0], point[2]), fontsize=6, xytext=(3, 2),
                        textcoords="offset points")  # fmt: skip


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
    errors = np.asarray(errors, dtype=np.float64).reshape(-1, len(MARKER_NAMES))
    fig, axes = _marker_grid()
    finite = errors[np.isfinite(errors)]
    top = float(np.percentile(finite, 99)) if finite.size else 1.0
    bins = np.linspace(0.0, max(top, 1.0), 30)
    for ax, name, column in zip(axes, MARKER_NAMES, errors.T):
        column = column[np.isfinite(column)]
        ax.hist(np.minimum(column, bins[-1]), bins=bins, color="tab:blue")
        if column.size:
            ax.axvline(np.mean(column), c="k", lw=1)
        ax.set_title(f"{name.replace('_', ' ')}: mean {np.mean(column):.1f} mm", fontsize=9)
    return _finish_grid(fig, axes, "3-D error (mm)", title, path)


def _marker_grid():
    """A figure with one small panel per marker (3 × 5, two left empty)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14.0, 8.0), layout="constrained")
    return fig, fig.subplots(3, 5).ravel()


def _finish_grid(fig, axes, xlabel, title, path):
    for ax in axes[len(MARKER_NAMES) :]:
        ax.axis("off")
    axes[10].set_xlabel(xlabel)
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
    title, path
        As for :func:`plot_error_histograms`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .stats import sigma_bounds

    distances = np.asarray(distances, dtype=np.float64).reshape(-1, len(MARKER_NAMES))
    bounds = sigma_bounds(dims)
    fig, axes = _marker_grid()
    for ax, name, column in zip(axes, MARKER_NAMES, distances.T):
        column = column[np.isfinite(column)]
        ax.hist(column, bins=30, color="tab:orange")
        for k, bound in enumerate(bounds, start=1):
            ax.axvline(bound, c="k", lw=0.8, ls=("-", "--", ":")[k - 1])
        ax.set_title(name.replace("_", " "), fontsize=9)
    return _finish_grid(
        fig, axes, "Mahalanobis distance (lines: 1σ, 2σ, 3σ)", title, path
    )  # fmt: skip


def plot_run_histograms(runs, *, truth=None, frame=None, units="mm", title="", path=None):
    """Each marker's Monte-Carlo runs in the coronal plane around their mean (thesis Figs. 45–47).

    One panel per marker, seen from the front (the subject's left to the
    right, up up), in mm from the runs' mean: a 2-D histogram of the runs
    (their dots when fewer than :data:`MIN_HISTOGRAM_RUNS`), the mean (+)
    and the truth (×; an arrow at the panel's edge with its distance when it
    lies outside). The title gives the RMS spread in the plane and along the
    depth (back).

    Parameters
    ----------
    runs : (r, 13, 3) float
        The runs' markers in the scan's frame and ``units``
        (:attr:`geomark.montecarlo.MonteCarlo.runs`).
    truth : MarkerSet, optional
        The scan's truth, in its frame.
    frame : dict, optional
        The markers' frame (``MarkerSet.frame``): its ``rotation`` turns the
        scan's axes into the body's (left, back, up); without one the scan is
        taken to be in the CAESAR frame.
    units : str
        Units of ``runs``.
    title : str
    path : str or os.PathLike, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    body = _body_axes(frame)
    runs = body(np.asarray(runs, dtype=np.float64), units)
    mean = runs.mean(axis=0)
    true = None if truth is None else body(truth.to_array(), truth.units) - mean
    fig, axes = _marker_grid()
    for m, (ax, name) in enumerate(zip(axes, MARKER_NAMES)):
        offsets = runs[:, m] - mean[m]
        coronal = offsets[:, [0, 2]]
        reach = max(float(np.abs(coronal).max()) * 1.25, 1.0)
        if len(runs) >= MIN_HISTOGRAM_RUNS:
            edges = np.linspace(-reach, reach, 16)
            ax.hist2d(coronal[:, 0], coronal[:, 1], bins=[edges, edges], cmap="Blues")
        else:
            ax.plot(coronal[:, 0], coronal[:, 1], "o", c="tab:blue", ms=4, alpha=0.6, mew=0)
        ax.plot(0.0, 0.0, "+", c="k", ms=12, mew=1.5)
        if true is not None and np.isfinite(true[m]).all():
            _draw_truth(ax, true[m][[0, 2]], reach)
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        spread = np.sqrt((coronal**2).sum(axis=1).mean())
        depth = np.sqrt((offsets[:, 1] ** 2).mean())
        ax.set_title(f"{name.replace('_', ' ')}: {spread:.1f} mm (depth {depth:.1f})", fontsize=9)
    key = axes[len(MARKER_NAMES)]
    key.plot([], [], "+", c="k", ms=12, mew=1.5, label="mean of the runs")
    key.plot([], [], "x", c="tab:red", ms=9, mew=2, label="truth (→: outside the panel)")
    if len(runs) >= MIN_HISTOGRAM_RUNS:
        key.plot([], [], "s", c="tab:blue", ms=9, label="runs (darker: more)")
    else:
        key.plot([], [], "o", c="tab:blue", ms=5, alpha=0.6, label="a run")
    key.legend(loc="center", fontsize="medium", frameon=False)
    axes[10].set_ylabel("up (mm from the mean)")
    title = title or f"{len(runs)} Monte-Carlo runs"
    return _finish_grid(fig, axes, "subject's left (mm from the mean)", title, path)


def plot_runs_over_projection(
    points, runs, *, truth=None, frame=None, units="mm", title="", path=None
):
    """The Monte-Carlo runs over the scan seen from the front (thesis Fig. 48).

    The scan's points projected on the coronal plane (grey), every run's
    markers (a colour per marker), their means (+) and the truth (×), in mm
    of the body's frame (the subject's left to the right).

    Parameters
    ----------
    points : (n, 3) float
        The scan's points, in its frame and ``units``.
    runs, truth, frame, units, title, path
        As for :func:`plot_run_histograms`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    body = _body_axes(frame)
    points = np.asarray(points, dtype=np.float64)
    shown = body(points[:: max(1, len(points) // MAX_PLOT_POINTS)], units)
    runs = body(np.asarray(runs, dtype=np.float64), units)
    fig = Figure(figsize=(6.5, 9.0), layout="constrained")
    ax = fig.subplots()
    ax.scatter(shown[:, 0], shown[:, 2], s=0.3, c="0.8", linewidths=0, rasterized=True)
    for m in range(len(MARKER_NAMES)):
        ax.plot(runs[:, m, 0], runs[:, m, 2], "o", c=f"C{m % 10}", ms=3, alpha=0.5, mew=0)
    mean = runs.mean(axis=0)
    ax.plot(mean[:, 0], mean[:, 2], "+", c="k", ms=9, mew=1.2, label="mean of the runs")
    if truth is not None:
        true = body(truth.to_array(), truth.units)
        ax.plot(true[:, 0], true[:, 2], "x", c="tab:red", ms=7, mew=1.5, label="truth")
    for name, (x, _, z) in zip(MARKER_NAMES, mean):
        ax.annotate(name.replace("_", " "), (x, z), fontsize=6, xytext=(4, 2),
                    textcoords="offset points")  # fmt: skip
    ax.set_aspect("equal")
    ax.set_xlabel("subject's left (mm)")
    ax.set_ylabel("up (mm)")
    ax.legend(loc="lower right", fontsize="small", framealpha=0.8)
    ax.set_title(title or f"{len(runs)} Monte-Carlo runs over the scan")
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig


#: Fewer Monte-Carlo runs than this are drawn as dots, not as a 2-D histogram.
MIN_HISTOGRAM_RUNS = 30


def _body_axes(frame):
    """A function turning scan coordinates in some units into mm along left, back, up."""
    from .units import mm_per_unit

    rotation = None if not frame or frame.get("rotation") is None else frame["rotation"]
    rotation = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    return lambda xyz, units: (xyz * mm_per_unit(units)) @ rotation.T


def _draw_truth(ax, offset, reach):
    """The truth at ``offset`` (mm) from the mean; at the edge with its distance when outside."""
    distance = float(np.linalg.norm(offset))
    if np.abs(offset).max() <= 0.92 * reach:
        ax.plot(*offset, "x", c="tab:red", ms=9, mew=2)
        return
    edge = offset / np.abs(offset).max() * reach * 0.8
    ax.annotate(
        f"truth {distance:.0f} mm", xy=edge, xytext=edge * 0.35, fontsize=7, color="tab:red",
        ha="center", arrowprops={"arrowstyle": "->", "color": "tab:red"},
    )  # fmt: skip


#: At most this many scan points are drawn by :func:`show3d` (a browser keeps
#: ~30 k points interactive; a scan has ~250 k).
MAX_3D_POINTS = 30_000


def show3d(
    scan, markers=None, truth=None, *, max_points=MAX_3D_POINTS, rng=0, title=None, path=None
):
    """An interactive 3-D view of a scan, its markers and their truth (plotly).

    The figure has one trace per kind, named so that code (and tests) can
    find them: ``"scan"`` (the points, a random subset of at most
    ``max_points``), ``"markers"`` (the 13 estimated markers, labelled),
    ``"truth"`` (the 13 truth markers) and ``"error"`` (one line from each
    truth marker to its estimate; hovering shows the distance in mm). It
    renders offline in a notebook and in a standalone HTML file
    (:func:`write_html`).

    Parameters
    ----------
    scan : geomark.io.Scan or (n, 3) float
        The points, in the scan's own frame and units.
    markers : MarkerSet, optional
        Estimated markers of that scan (same frame and units, as
        :func:`geomark.estimate_markers` returns them).
    truth : MarkerSet, optional
        Truth markers in the scan's frame; converted to the markers' units
        when they differ.
    max_points : int
        Largest number of scan points drawn, >= 1.
    rng : int or numpy.random.Generator
        Seed of the subset of points drawn.
    title : str, optional
        Default: the scan's name and, with a truth, the mean error.
    path : str or os.PathLike, optional
        Also write the figure there as a standalone HTML file (:func:`write_html`).

    Returns
    -------
    plotly.graph_objects.Figure

    Raises
    ------
    InputError
        Points that are not (n, 3) finite numbers, or a ``max_points`` below 1.
    MissingExtraError
        plotly is not installed.

    Examples
    --------
    >>> import numpy as np
    >>> fig = show3d(np.random.default_rng(0).normal(size=(500, 3)), max_points=100)
    >>> [trace.name for trace in fig.data], len(fig.data[0].x)
    (['scan'], 100)
    """
    from ._validation import check_points, check_rng
    from .errors import InputError, require

    go = require("plotly.graph_objects", "notebooks")
    points = check_points(getattr(scan, "points", scan), name="scan points")
    if not isinstance(max_points, (int, np.integer)) or isinstance(max_points, bool):
        max_points = 0
    if max_points < 1:
        raise InputError(f"expected max_points as a positive integer, got {max_points!r}")
    if len(points) > max_points:
        keep = np.sort(check_rng(rng).choice(len(points), size=int(max_points), replace=False))
        points = points[keep]
    units = markers.units if markers is not None else getattr(scan, "units", None) or ""
    up = (markers.frame.get("up") if markers is not None else None) or (0.0, 0.0, 1.0)
    up = [float(v) for v in up]
    fig = go.Figure()
    fig.add_trace(
        go.Scatter3d(
            name="scan",
            x=points[:, 0],
            y=points[:, 1],
            z=points[:, 2],
            mode="markers",
            marker={"size": 1.5, "color": "#7f7f7f", "opacity": 0.4},
            hoverinfo="skip",
        )
    )
    errors = None
    if markers is not None:
        estimated = markers.to_array()
        flags = [", ".join(markers.flags[name]) or "no flags" for name in MARKER_NAMES]
        fig.add_trace(_marker_trace(go, "markers", estimated, flags, "#d62728", units))
    if truth is not None:
        from .units import mm_per_unit

        target = units or truth.units
        true = truth.to_array() * mm_per_unit(truth.units) / mm_per_unit(target)
        fig.add_trace(_marker_trace(go, "truth", true, ["truth"] * len(true), "#2ca02c", target))
        if markers is not None:
            from .evaluate import marker_errors

            errors = marker_errors(markers, truth)
            fig.add_trace(_error_trace(go, estimated, true, errors))
    if title is None:
        title = getattr(scan, "name", "") or "scan"
        if errors is not None:
            mean, worst = np.nanmean(errors), np.nanmax(errors)
            title += f": error vs truth mean {mean:.1f} mm, max {worst:.1f} mm"
    fig.update_layout(
        title=title,
        scene={
            "aspectmode": "data",
            "xaxis_title": "x",
            "yaxis_title": "y",
            "zaxis_title": "z",
            # the whole body from the front-left, the scan's up direction up
            "camera": {"up": dict(zip("xyz", up)), "eye": {"x": 1.0, "y": -2.8, "z": 0.5}},
        },
        legend={"itemsizing": "constant"},
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
    )
    if path is not None:
        write_html(fig, path)
    return fig


def write_html(fig, path):
    """Write a plotly figure as one standalone HTML file that works offline.

    plotly.js is embedded (no CDN), and the file is written atomically: whole
    or not at all.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
        E.g. from :func:`show3d`.
    path : str or os.PathLike
        Ending in ``.html`` or ``.htm``.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        A path that cannot take the file (see :func:`geomark.io.check_output_path`).
    """
    from .io import _write_atomic, check_output_path

    path = check_output_path(path, what="HTML view", suffixes=(".html", ".htm"))
    html = fig.to_html(include_plotlyjs=True, full_html=True, div_id="geomark-view")
    return _write_atomic(path, lambda f: f.write(html.encode("utf-8")), what="HTML view")


def _marker_trace(go, name, xyz, notes, colour, units):
    """The 13 markers as labelled points; hovering names each with its note."""
    symbol = "circle" if name == "markers" else "diamond"
    labels = [marker.replace("_", " ") for marker in MARKER_NAMES]
    return go.Scatter3d(
        name=name,
        x=xyz[:, 0],
        y=xyz[:, 1],
        z=xyz[:, 2],
        mode="markers+text" if name == "markers" else "markers",
        text=labels,
        textfont={"size": 10},
        customdata=notes,
        marker={"size": 4, "color": colour, "symbol": symbol},
        hovertemplate=f"%{{text}} ({name})<br>%{{x:.1f}}, %{{y:.1f}}, %{{z:.1f}} {units}"
        "<br>%{customdata}<extra></extra>",
    )


def _error_trace(go, estimated, true, errors):
    """One line per marker from truth to estimate, broken by gaps (None)."""
    xyz = [[], [], []]
    text = []
    for name, a, b, error in zip(MARKER_NAMES, true, estimated, errors):
        for axis in range(3):
            xyz[axis] += [float(a[axis]), float(b[axis]), None]
        text += [f"{name.replace('_', ' ')}: {error:.1f} mm"] * 2 + [None]
    return go.Scatter3d(
        name="error",
        x=xyz[0],
        y=xyz[1],
        z=xyz[2],
        mode="lines",
        line={"color": "#ff7f0e", "width": 5},
        text=text,
        hovertemplate="%{text}<extra>error</extra>",
    )


def plot_segmenter_comparison(comparison, *, path=None):
    """The centres of every segmenter on one scan, a panel each (thesis Figs. 10 and 15).

    Each panel shows the scan's projection (grey), its alpha hull (blue) and
    the first seed's centres: inside the body as red dots, outside it (pruned
    before labelling) as black crosses; its title the centres' count and the
    segmenter's marker error (mean over the seeds) or why it failed.

    Parameters
    ----------
    comparison : geomark.compare.ScanComparison
        One scan of :func:`geomark.compare.compare_segmenters`.
    path : str or os.PathLike, optional
        Write the figure there (PNG, PDF, ... by suffix).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    results = list(comparison.results.values())
    shown = comparison.points2d
    centres = [r.runs[0].centres for r in results if r.runs[0].centres is not None]
    drawn = np.vstack([shown, *centres])
    low, high = drawn.min(axis=0), drawn.max(axis=0)
    margin = 0.04 * (high - low).max()
    low, high = low - margin, high + margin
    # panels as tall as the drawn extent asks at their width, plus room for the titles
    width = 2.6
    height = width * (high[0] - low[0]) / (high[1] - low[1])
    fig = Figure(figsize=(width * len(results) + 0.6, height + 1.6), layout="constrained")
    axes = fig.subplots(1, len(results), sharex=True, sharey=True, squeeze=False)[0]
    axes[0].set_xlim(low[1], high[1])
    axes[0].set_ylim(low[0], high[0])
    for ax, result in zip(axes, results):
        ax.scatter(shown[:, 1], shown[:, 0], s=0.3, c="0.75", linewidths=0, rasterized=True)
        _draw_hull(ax, comparison.hull.polygon, lw=0.7)
        run = result.runs[0]
        title = result.segmenter
        if run.centres is None:
            title += "\nfailed"
        else:
            inside, outside = run.centres[~run.outside], run.centres[run.outside]
            ax.plot(inside[:, 1], inside[:, 0], "o", c="tab:red", ms=5, label="inside")
            ax.plot(outside[:, 1], outside[:, 0], "x", c="k", ms=8, mew=2, label="outside")
            title += f"\n{len(run.centres)} centres, {len(outside)} outside"
        if np.isfinite(result.error):
            title += f"\nerror {result.error:.0f} mm"
        elif run.failure:
            title += "\n" + run.failure.partition(":")[0]
        ax.set_title(title, fontsize="medium")
        ax.set_aspect("equal")
        ax.set_xlabel("lateral (+ left)")
    axes[0].set_ylabel("normalised height")
    axes[0].legend(loc="upper left", fontsize="small", framealpha=0.8)
    seeds = len(results[0].runs)
    fig.suptitle(
        f"{comparison.scan}: centres of seed {results[0].runs[0].seed}; "
        f"errors are the mean over {seeds} seed{'s' * (seeds > 1)}"
    )
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_calibration(
    levels, observed, *, faint=None, factors=None, within=None, reference=None, by_group=None,
    title="", path=None,
):  # fmt: skip
    """Draw the calibration of uncertainty radii: observed coverage against the nominal.

    Parameters
    ----------
    levels : (m,) float
        Nominal quantile levels q the radii were fitted at.
    observed : dict of str to (m,) float
        Per label, the share of true markers found within the radius of each
        level (drawn as lines; on the diagonal when calibrated).
    faint : dict of str to (m,) float, optional
        Further curves (e.g. one per marker), thin and grey.
    factors : (k,) float, optional
        Factors of the 68 % radius; with ``within``, a panel of its own.
    within : dict of str to (k,) float, optional
        Per label, the share within each factor x the 68 % radius.
    reference : (k,) float, optional
        The shares an error of known shape would give at ``factors`` (dashed).
    by_group : dict of str to dict of str to float, optional
        Per label, the share within the 68 % radius in each group of markers
        (flagged, single view, ...): a panel of grouped bars.
    title : str
    path : str or os.PathLike, optional
        Write the figure there.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    extra = [factors is not None and bool(within), bool(by_group)]
    fig = Figure(figsize=(5.0 * (1 + sum(extra)), 4.6), layout="constrained")
    axes = list(np.atleast_1d(fig.subplots(1, 1 + sum(extra))))
    ax = axes.pop(0)
    for i, curve in enumerate((faint or {}).values()):
        ax.plot(levels, curve, c="0.8", lw=0.7, label="per marker" if i == 0 else None)
    ax.plot([0, 1], [0, 1], "k--", lw=1, label="nominal")
    for label, curve in observed.items():
        ax.plot(levels, curve, "o-", ms=3, label=label)
    ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="nominal level q", ylabel="observed coverage")
    ax.set_title("calibration curve", fontsize="medium")
    ax.legend(fontsize="x-small", loc="upper left")
    if extra[0]:
        ax = axes.pop(0)
        if reference is not None:
            ax.plot(factors, reference, "k--", lw=1, label="3-D Gaussian")
        for label, curve in within.items():
            ax.plot(factors, curve, "o-", ms=3, label=label)
        ax.axhline(0.68, c="0.6", lw=0.7)
        ax.axvline(1.0, c="0.6", lw=0.7)
        ax.set(ylim=(0, 1), xlabel="k (x the 68 % radius)", ylabel="share within k x radius")
        ax.set_title("coverage of scaled radii", fontsize="medium")
        ax.legend(fontsize="x-small", loc="lower right")
    if extra[1]:
        ax = axes.pop(0)
        groups = list(next(iter(by_group.values())))
        width = 0.8 / len(by_group)
        for i, (label, shares) in enumerate(by_group.items()):
            x = np.arange(len(groups)) + (i - (len(by_group) - 1) / 2) * width
            ax.bar(x, [shares[g] for g in groups], width, label=label)
        ax.axhline(0.68, c="k", ls="--", lw=1)
        ax.set_xticks(np.arange(len(groups)), groups, rotation=30, ha="right")
        ax.set(ylim=(0, 1.35), ylabel="share within the 68 % radius")
        ax.set_yticks(np.linspace(0, 1, 6))  # the room above 1 is the legend's
        ax.set_title("68 % coverage by group of markers", fontsize="medium")
        ax.legend(fontsize="x-small", loc="upper center")
    if title:
        fig.suptitle(title)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
