"""Shape of the projected body: alpha hull, pruning, medial-axis skeletons."""

from .hull import (
    ALPHA,
    alpha_hull,
    alpha_hull_reference,
    fill_holes,
    hull_parts,
    prune_links,
    prune_nodes,
)
from .skeleton import SkeletonGraph, scanline_medial_axis, voronoi_medial_axis

__all__ = [
    "ALPHA",
    "SkeletonGraph",
    "alpha_hull",
    "alpha_hull_reference",
    "fill_holes",
    "hull_parts",
    "prune_links",
    "prune_nodes",
    "scanline_medial_axis",
    "voronoi_medial_axis",
]
