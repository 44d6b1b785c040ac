"""The body's parts in 3-D: legs, arms, torso and head, from horizontal slabs.

:func:`find_parts` follows the legs up from the feet, slab by slab, to where
they meet (the crotch): a hand hanging beside a thigh is a piece of its
own, or, where it lies on the thigh, what stands out of the leg's outline
in the slab below. Each slab above the crotch is taken apart into the torso
and what lies beside it: pieces that do not touch the torso in 3-D, and the
part beyond a :func:`~geomark.solid.sections.crease` where a limb lies
against it. Those pieces, on each side, are the arm; above the narrowest
slab under the head (the neck) is the head. No step reads the coronal
silhouette, so an arm pressed against the body, or a forearm held in front
of it, is still found.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from ..errors import NotAHumanScanError
from ..preprocess import connected_pieces
from .sections import circle_centre, crease, cut_slabs, group_quantile, group_range

#: Slab thickness, as a fraction of stature (about 10 mm).
SLAB = 0.006
#: The legs are taken up from this height (above the feet, which can touch).
LEG_START = 0.06
#: A crease is set back at least this many grid cells (and 8 mm), see _crease_scale.
CREASE_DEPTH = 0.4
#: Where the legs meet above this height, it is the crotch; lower down they
#: only touch (knees together) and are split between their centres.
MIN_CROTCH = 0.38
#: The trunk's midline and whether its back was seen are read in this band of stature.
TRUNK_BAND = (0.55, 0.75)
#: The neck is the narrowest slab of the trunk in this band of stature.
NECK_BAND = (0.79, 0.93)
#: An arm's horizontal section is at most this wide (of stature): wider
#: pieces beyond a crease are the shoulder's slope, not an arm.
MAX_LIMB_WIDTH = 0.075
#: A limb's section beyond a crease is at most LIMB_DEPTH times as deep
#: (front to back) as it is wide, or HAND_DEPTH of stature deep (a hand
#: hanging palm in); what lies deeper is the trunk behind it.
LIMB_DEPTH = 1.4
HAND_DEPTH = 0.065
#: No arm reaches above this height (of stature; the acromia are at ~0.82).
ARM_TOP = 0.86
#: Two legs are apart (separate pieces, or one piece with a gap across it
#: between the legs' centres wider than LEGS_GAP grid cells, which the grid
#: joins on a sparse scan) in at least this many slabs below the crotch: a
#: pole split down its middle is not two legs.
MIN_APART = 5
LEGS_GAP = 0.8
#: A piece nearer than this to a leg's last centre continues the leg (of stature).
LEG_STEP = 0.07
#: A leg's outline from the slab below, in this many bins of angle round
#: its centre, tells what lies against the leg (a hand on the thigh).
OUTLINE_BINS = 36
#: Where a hanging hand lies against its thigh: from the outer side (0°)
#: round to the front (90°). Behind is the buttock's fold, inside the
#: other thigh. (Tune and report: every touching hand's middle is 3-75°.)
HAND_SECTOR = (0.0, 90.0)
#: No fingertip hangs lower, of stature: acromial height less the
#: shoulder-elbow and forearm-hand lengths is 0.288 or more in all 6,068
#: ANSUR II adults.
HAND_LOW = 0.29
#: Points this far outside the leg's outline (mm, or half a grid cell for
#: a sparse scan) lie on something against the leg ...
OUTLINE_TOLERANCE = 10.0
#: ... which is a hand when some of it stands this much further out (mm; a
#: hand is 20-30 mm thick, a thigh's bulge grows a few mm a slab).
HAND_PROUD = 5.0
#: Up to this many bins of the outline emptied where a hand lay are filled
#: between their neighbours, so the outline under a hand grows with the leg.
OUTLINE_FILL = 6
#: Near the crotch a leg's section whose centre moved more than LEG_JUMP of
#: its radius from the slab below took in something else (a hand in front
#: of the thigh, the other thigh's top): the slab is skipped for that leg
#: (tune population: all markers 13.24 -> 13.13 mm; 5 % of the legs' largest
#: steps exceed 0.9 of the radius, mostly there).
LEG_JUMP = 1.0


@dataclasses.dataclass(frozen=True)
class Parts:
    """A standing body taken apart in 3-D.

    Attributes
    ----------
    stature : float
        mm.
    midline : float
        Lateral position of the body's middle (x), mm.
    crotch : float
        Height where the legs meet, mm.
    neck : float
        Height of the narrowest slab under the head, mm.
    all_round : bool
        Whether the back was scanned as well as the front (not a single view).
    legs : dict of int to (k, 4) float
        Per side (+1 left, -1 right): the leg's sections from the foot up,
        rows (z, x, y, radius) with (x, y) the section's circle centre.
    arms : dict of int to (m, 3) float
        Per side: the arm's points (none when not found).
    head : (h, 3) float
        The points above the neck.
    torso : (t, 3) float
        The trunk's points between the crotch and the neck, arms taken off.
    """

    stature: float
    midline: float
    crotch: float
    neck: float
    all_round: bool
    legs: dict
    arms: dict
    head: np.ndarray
    torso: np.ndarray


def find_parts(points, stature, *, point_spacing=None):
    """Take a standing body's points apart into legs, arms, torso and head.

    Parameters
    ----------
    points : (n, 3) float
        The prepared scan: mm, CAESAR frame, floor at z = 0.
    stature : float
        mm.
    point_spacing : float, optional
        Typical distance between neighbouring points, mm (measured when not given).

    Returns
    -------
    Parts

    Raises
    ------
    NotAHumanScanError
        Two legs cannot be followed from the feet.
    """
    points = np.asarray(points, dtype=np.float64)
    if point_spacing is None:
        point_spacing = measure_spacing(points)
    # a sparse scan (a single flash view: ~9 mm pixels) needs thicker slabs
    # and coarser cells for its slabs to hold whole rings
    cell = float(np.clip(2.5 * point_spacing, 8.0, 30.0))
    slabs = cut_slabs(points, max(SLAB * stature, 2.5 * point_spacing))
    midline, all_round = trunk_view(points, stature)
    legs, crotch, loose = _follow_legs(slabs, stature, cell, midline)
    arms = {side: [loose[side]] for side in (1, -1)}
    torso, widths = [], []
    # round the crotch the thighs may still be apart, neither reaching over
    # the midline: the trunk reaches as far out as the legs' tops
    reach = max(side * (legs[side][-1, 1] - midline) + legs[side][-1, 3] for side in (1, -1))
    for i in range(slabs.index(crotch), slabs.index(NECK_BAND[1] * stature) + 1):
        pts = slabs.take(i)
        if len(pts) < 5:
            widths.append((slabs.height(i), np.inf))
            continue
        body, beside = _split_trunk(pts, cell, midline, all_round, reach, stature)
        widths.append((slabs.height(i), np.ptp(body[:, 0]) if len(body) else np.inf))
        torso.append(body)
        for side in (1, -1):
            arms[side].append(beside[side])
    neck = _neck(np.array(widths), stature)
    torso = np.concatenate(torso) if torso else np.zeros((0, 3))
    torso = torso[torso[:, 2] < neck]
    arm_points = {}
    for side in (1, -1):
        cloud = np.concatenate(arms[side]) if arms[side] else np.zeros((0, 3))
        arm_points[side] = cloud[cloud[:, 2] < min(neck, ARM_TOP * stature)]
    head = points[points[:, 2] >= neck]
    return Parts(stature, midline, crotch, neck, all_round, legs, arm_points, head, torso)


def trunk_view(points, stature):
    """The trunk's midline (x, mm) and whether its back was seen
    (:func:`seen_all_round`), both read in :data:`TRUNK_BAND` of stature."""
    z = points[:, 2]
    band = points[(z >= TRUNK_BAND[0] * stature) & (z < TRUNK_BAND[1] * stature)]
    midline = float(np.median(band[:, 0])) if len(band) else 0.0
    return midline, seen_all_round(band, midline, stature)


def seen_all_round(band, midline, stature):
    """Whether the scanner saw the back as well as the front.

    Round the trunk's midline an all-round scan has points on the chest and
    on the back, a body depth apart; a single view only the front.
    """
    middle = band[np.abs(band[:, 0] - midline) < 0.015 * stature]
    if len(middle) < 20:
        return True
    slab = np.floor(middle[:, 2] / (SLAB * stature)).astype(np.int64)
    _, first = np.unique(slab, return_inverse=True)
    low, high = group_range(first, middle[:, 1])
    return bool(np.median(high - low) > 0.06 * stature)


def measure_spacing(points, *, sample=2000):
    """Typical distance between neighbouring points, mm: the median distance
    to the 4th nearest neighbour (on an even sample) - a scan's grid step,
    and for randomly strewn points the gaps they leave, not the near pairs."""
    step = max(1, len(points) // sample)
    tree = cKDTree(points)
    d, _ = tree.query(points[::step], k=5)
    return float(np.median(d[:, 4]))


def centre_line(cloud, *, start=None, step=15.0, k=8, sample=1500, reach=None):
    """A limb's centre line: its points ordered by the distance along the limb.

    The points are joined to their ``k`` nearest neighbours and ordered by
    the shortest path from ``start`` (default: the highest point) through
    that graph, so the order follows a bent limb round its bend; the means
    of every ``step`` mm of that path are the line.

    With ``reach`` (mm), each step's mean keeps only the points within
    ``reach`` of its point nearest to the line so far: where something else
    touching the limb lies as far along the path (a strip of the hip beside
    a hanging hand, taken with the arm), the line follows the limb and not
    the mean of the two.

    Returns
    -------
    (j, 3) float, (j,) float
        The line's points from ``start`` outwards, and their path length, mm.
    """
    cloud = np.asarray(cloud, dtype=np.float64)
    if len(cloud) < 10:
        return np.zeros((0, 3)), np.zeros(0)
    stride = max(1, len(cloud) // sample)
    nodes = cloud[::stride]
    tree = cKDTree(nodes)
    distance, neighbour = tree.query(nodes, k=min(k + 1, len(nodes)))
    rows = np.repeat(np.arange(len(nodes)), neighbour.shape[1] - 1)
    graph = sparse.coo_matrix(
        (distance[:, 1:].ravel(), (rows, neighbour[:, 1:].ravel())), shape=(len(nodes),) * 2
    ).tocsr()
    graph = _joined(graph, nodes)
    origin = int(np.argmax(nodes[:, 2])) if start is None else int(tree.query(start)[1])
    along = csgraph.dijkstra(graph, directed=False, indices=origin)
    reached = np.isfinite(along)
    nodes, along = nodes[reached], along[reached]
    bins = np.floor(along / step).astype(np.int64)
    if reach is not None:
        keep = _followed(nodes, bins, reach)
        nodes, along, bins = nodes[keep], along[keep], bins[keep]
    counts = np.bincount(bins)
    filled = counts > 0
    line = np.stack([np.bincount(bins, weights=nodes[:, c])[filled] for c in range(3)], axis=1)
    line /= counts[filled][:, None]
    lengths = np.bincount(bins, weights=along)[filled] / counts[filled]
    return line, lengths


def _followed(nodes, bins, reach):
    """Which nodes each step of a centre line keeps: those within ``reach``
    of the step's node nearest to the previous step's mean (all of the first)."""
    order = np.argsort(bins, kind="stable")
    starts = np.searchsorted(bins[order], np.arange(bins.max() + 2))
    keep = np.zeros(len(nodes), dtype=bool)
    last = None
    for a, b in zip(starts[:-1], starts[1:]):
        members = order[a:b]
        if not len(members):
            continue
        if last is not None:
            points = nodes[members]
            nearest = points[np.argmin(np.linalg.norm(points - last, axis=1))]
            members = members[np.linalg.norm(points - nearest, axis=1) < reach]
        keep[members] = True
        last = nodes[members].mean(axis=0)
    return keep


def _joined(graph, nodes):
    """The graph with each of its pieces linked to the nearest other piece, so
    that a sparse or gappy limb is one path (slabs of a single view can miss)."""
    count, piece = csgraph.connected_components(graph, directed=False)
    if count == 1:
        return graph
    extra = []
    for p in range(count):
        inside, outside = np.flatnonzero(piece == p), np.flatnonzero(piece != p)
        d, j = cKDTree(nodes[outside]).query(nodes[inside])
        best = int(np.argmin(d))
        extra.append((inside[best], outside[j[best]], d[best]))
    rows, cols, weights = (np.array(v) for v in zip(*extra))
    link = sparse.coo_matrix((weights, (rows, cols)), shape=graph.shape).tocsr()
    return _joined(graph + link, nodes)


def _follow_legs(slabs, stature, cell, midline):
    """The two legs' sections from the feet up, the crotch height, and the
    pieces beside the legs (hands hanging below the crotch) per side."""
    reach = LEG_STEP * stature
    sections = {1: [], -1: []}
    outline = {}
    loose = {1: [], -1: []}
    last = {}
    crotch = None
    apart = 0  # slabs where the two legs are separate pieces
    for i in range(slabs.index(LEG_START * stature), slabs.index(0.62 * stature) + 1):
        pts = slabs.take(i)
        if len(pts) < 8:
            continue
        z = slabs.height(i)
        labels = connected_pieces(pts[:, :2], cell)
        pieces = [pts[labels == j] for j in range(labels.max() + 1)]
        pieces = [p for p in pieces if len(p) >= 5]
        if not last:
            pieces.sort(key=len, reverse=True)
            if len(pieces) >= 2 and np.sign(pieces[0][:, 0].mean() - midline) != np.sign(
                pieces[1][:, 0].mean() - midline
            ):
                legs = {int(np.sign(p[:, 0].mean() - midline)): p for p in pieces[:2]}
            elif pieces:
                legs = {
                    side: pieces[0][side * (pieces[0][:, 0] - midline) >= 0] for side in (1, -1)
                }
            else:
                continue
            if min(len(leg) for leg in legs.values()) < 5:
                continue  # one piece, all on one side: not yet two feet
            for side, leg in legs.items():
                sections[side].append(_section(leg, z))
                last[side] = sections[side][-1]
                outline[side] = _outline(leg, last[side], side, None)
            continue
        nearest = {}
        for side in (1, -1):
            centre = last[side][1:3]
            # how far each piece lies outside the leg's last section: a thick
            # thigh's own surface is more than ``reach`` from its centre
            gaps = [np.min(np.hypot(*(p[:, :2] - centre).T)) - last[side][3] for p in pieces]
            j = int(np.argmin(gaps)) if gaps else -1
            nearest[side] = j if j >= 0 and gaps[j] < reach else -1
        if nearest[1] == nearest[-1] and nearest[1] >= 0:
            if z >= MIN_CROTCH * stature:
                crotch = z
                break
            # knees or thighs touching: split between the two legs' centres
            both = pieces[nearest[1]]
            cut = (last[1][1] + last[-1][1]) / 2
            legs = {side: both[side * (both[:, 0] - cut) >= 0] for side in (1, -1)}
            apart += _gap_across(both[:, 0], last[-1][1], last[1][1]) > LEGS_GAP * cell
        else:
            legs = {side: pieces[j] for side, j in nearest.items() if j >= 0}
            apart += len(legs) == 2
        for side, leg in legs.items():
            hand = leg[:0]
            if z >= HAND_LOW * stature:
                leg, hand = _off_the_outline(leg, last[side], outline[side], side, cell)
                loose[side].append(hand)
            if len(leg) >= 5:
                section = _section(leg, z)
                if z > MIN_CROTCH * stature and _jumped(section, last[side]):
                    continue  # the piece took in a hand or the other thigh
                outline[side] = _outline(leg, section, side, outline[side], hand)
                sections[side].append(section)
                last[side] = section
        used = set(nearest.values())
        for j, piece in enumerate(pieces):
            side = 1 if piece[:, 0].mean() >= midline else -1
            # a hand hangs beside its thigh; pieces between the legs are not arms
            if j not in used and side * (piece[:, 0].mean() - last[side][1]) > last[side][3]:
                loose[side].append(piece)
    if apart < MIN_APART or len(sections[1]) < 5 or len(sections[-1]) < 5:
        raise NotAHumanScanError(
            "expected two legs standing on the floor, found "
            + (
                f"them apart in only {apart} slabs"
                if apart < MIN_APART
                else f"{sum(len(s) >= 5 for s in sections.values())} that could be followed up"
            )
        )
    if crotch is None:
        crotch = min(last[1][0], last[-1][0])
    legs = {side: np.array(rows) for side, rows in sections.items()}
    loose = {s: np.concatenate(p) if p else np.zeros((0, 3)) for s, p in loose.items()}
    return legs, crotch, loose


def _gap_across(x, low, high):
    """The widest stretch across (mm) between ``low`` and ``high`` holding none
    of the points' ``x``: the space between two legs that one piece holds."""
    between = np.sort(x[(x > low) & (x < high)])
    return float(np.diff(np.r_[low, between, high]).max()) if high > low else 0.0


def _jumped(section, last):
    """Whether a leg's section (z, x, y, r) moved sideways from the one below
    by more than :data:`LEG_JUMP` of that one's radius."""
    return bool(np.hypot(*(section[1:3] - last[1:3])) > LEG_JUMP * last[3])


def _section(points, z):
    centre, radius = circle_centre(points[:, :2])
    return np.array([z, centre[0], centre[1], radius])


def _polar(points, section, side):
    """Angle (degrees from the leg's outer side, + towards the front) and
    distance (mm) of points round a leg's section (z, x, y, r)."""
    outward = side * (points[:, 0] - section[1])
    forward = section[2] - points[:, 1]
    return np.degrees(np.arctan2(forward, outward)), np.hypot(outward, forward)


def _angle_bin(angle):
    return np.floor((angle + 180.0) / 360.0 * OUTLINE_BINS).astype(np.int64) % OUTLINE_BINS


def _outline(leg, section, side, previous, hand=None):
    """A leg's outline in one slab: the median distance of its points from
    the section's centre in each bin of angle (:data:`OUTLINE_BINS`).

    The bins where a ``hand`` was taken off are emptied: what is left there
    is the hand's side, close to the skin, which would carry the outline out
    onto the hand a few mm a slab. Empty bins keep the slab below's
    distance, unless they are a run of at most :data:`OUTLINE_FILL` between
    bins with points: there the outline goes straight between them.
    """
    angle, distance = _polar(leg, section, side)
    radii = group_quantile(_angle_bin(angle), distance, OUTLINE_BINS, 0.5)
    if hand is not None and len(hand):
        radii[_angle_bin(_polar(hand, section, side)[0])] = np.nan
    known = np.flatnonzero(np.isfinite(radii))
    if 3 <= len(known) < OUTLINE_BINS:
        bins = np.arange(OUTLINE_BINS)
        after = np.searchsorted(known, bins)
        # the bins from the known one before each bin to the known one after it
        span = (known[after % len(known)] - known[after - 1]) % OUTLINE_BINS
        short = np.isnan(radii) & (span <= OUTLINE_FILL + 1)
        between = np.interp(bins, known, radii[known], period=OUTLINE_BINS)
        radii[short] = between[short]
    if previous is not None:
        radii = np.where(np.isfinite(radii), radii, previous)
    return radii


def _off_the_outline(leg, last, outline, side, cell):
    """A leg's slab, and what lies against its outer or front side (a hand).

    Points more than :data:`OUTLINE_TOLERANCE` outside the outline of the
    slab below (:func:`_outline`), within :data:`HAND_SECTOR`, are what lies
    against the leg; each of their pieces that stands out another
    :data:`HAND_PROUD` somewhere is taken off. Unlike a lateral cut, it
    takes a hand held on the front of the thigh without the thigh's side.
    """
    tolerance = max(OUTLINE_TOLERANCE, 0.5 * cell)
    angle, distance = _polar(leg, last, side)
    excess = distance - outline[_angle_bin(angle)]
    outside = (HAND_SECTOR[0] < angle) & (angle < HAND_SECTOR[1]) & (excess > tolerance)
    if outside.sum() < 5:
        return leg, leg[:0]
    pieces = connected_pieces(leg[outside, :2], cell)
    sizes = np.bincount(pieces)
    _, highest = group_range(pieces, excess[outside])
    hand = np.zeros(len(leg), dtype=bool)
    hand[np.flatnonzero(outside)] = (sizes[pieces] >= 5) & (
        highest[pieces] >= tolerance + HAND_PROUD
    )
    return leg[~hand], leg[hand]


def _crease_scale(cell):
    """Profile bins and the set-back a crease needs, for a scan's grid cell:
    a sparse scan's profiles are ragged by about its point spacing (a
    single flash view's cell is 30 mm; the crease between its chest and an
    upper arm at its side is 10-20 mm deep: on the tune population's flash
    scans the set-back of CREASE_DEPTH cells, against 0.8 before, took the
    upper arm off the trunk and the elbows' mean error fell from 24.6 to
    20.0 mm)."""
    return {"bin_width": max(10.0, 0.6 * cell), "depth": max(8.0, CREASE_DEPTH * cell)}


def _split_trunk(pts, cell, midline, all_round, reach, stature):
    """One slab above the crotch: the trunk's points, and per side what is beside it."""
    labels = connected_pieces(pts[:, :2], cell)
    sizes = np.bincount(labels)
    x_low, x_high = group_range(labels, pts[:, 0])
    y_low, y_high = group_range(labels, pts[:, 1])
    x_mean = np.bincount(labels, weights=pts[:, 0]) / sizes
    # the trunk: every piece reaching over the midline (an all-round scan's
    # ring breaks under the arms into a front and a back arc), else the largest
    across = (x_low <= midline) & (midline <= x_high)
    # near the crotch the thighs' tops may be apart, neither reaching over
    # the midline; beside a trunk that does, a piece wholly in front of it
    # or behind it is a forearm or hand held there, not the trunk
    near = ~across & (np.abs(x_mean - midline) < reach)
    if across.any():
        near &= (y_low <= y_high[across].max()) & (y_high >= y_low[across].min())
    over = np.flatnonzero(across | near)
    trunk = np.isin(labels, over) if len(over) else labels == np.argmax(sizes)
    body = pts[trunk]
    others = pts[~trunk]
    limb = (40.0, MAX_LIMB_WIDTH * stature)
    fine = _crease_scale(cell)
    beside = {}
    for side in (1, -1):
        mine = others[side * (others[:, 0] - midline) >= 0] if len(others) else others
        cut = crease(body[:, :2], midline, side, all_round=all_round, limb=limb, **fine)
        if cut is not None:
            attached = side * (body[:, 0] - cut) > 0
            attached[attached] = _round_limb(body[attached], side, HAND_DEPTH * stature)
            mine = np.concatenate([mine, body[attached]])
            body = body[~attached]
        beside[side] = mine
    return body, beside


def _round_limb(part, side, hand):
    """Which points beyond a crease are the limb: its section is about as deep
    as it is wide, or as deep as a hand (``hand`` mm) seen edge-on, so when the
    part is deeper (a forearm hanging against the hip, the buttock's side
    behind it), only that depth round the limb's outermost points is kept."""
    keep = np.ones(len(part), dtype=bool)
    if len(part) < 10:
        return keep
    depth = max(LIMB_DEPTH * np.ptp(part[:, 0]), hand)
    if np.ptp(part[:, 1]) <= depth:
        return keep
    outward = side * part[:, 0]
    outer = outward >= np.quantile(outward, 0.8)
    centre = np.median(part[outer, 1])
    return np.abs(part[:, 1] - centre) <= depth / 2


def _neck(widths, stature):
    """Height of the narrowest trunk slab in :data:`NECK_BAND` (smoothed over 3 slabs)."""
    z, w = widths[:, 0], widths[:, 1]
    band = (z >= NECK_BAND[0] * stature) & (z <= NECK_BAND[1] * stature) & np.isfinite(w)
    if band.sum() < 3:
        return 0.87 * stature
    zb, wb = z[band], w[band]
    smooth = np.convolve(wb, np.ones(3) / 3, mode="same")
    smooth[0], smooth[-1] = wb[0], wb[-1]
    return float(zb[int(np.argmin(smooth))])
