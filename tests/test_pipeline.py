"""The stages of marker estimation, alone and composed (geomark.pipeline)."""

import numpy as np
import pytest
import shapely
from sklearn.cluster import KMeans
from sklearn.preprocessing import StandardScaler

import geomark as gm
from geomark import pipeline
from geomark.errors import InputError, NotAHumanScanError
from geomark.estimate import estimate_markers
from geomark.evaluate import marker_errors
from geomark.markers import MARKER_NAMES
from geomark.shape import SkeletonGraph
from geomark.synth.procedural import make_body


@pytest.fixture(scope="module")
def body():
    return make_body(30_000, rng=11)


def test_the_stages_composed_by_hand_give_the_estimate(body):
    # what a notebook does: run each stage itself, with the estimator's seeds
    seeds = np.random.default_rng(4).integers(0, 2**63 - 1, size=2)
    prepared = pipeline.preprocess(body.points, rng=np.random.default_rng(seeds[0]))
    projection = pipeline.project(prepared)
    outline = pipeline.hull(projection.points2d)
    graph = pipeline.skeleton(outline)
    segmentation = pipeline.segment(
        projection.points2d, gm.SOM1D(), outline, rng=np.random.default_rng(seeds[1])
    )
    labelling = pipeline.label(segmentation, graph, outline)
    lifted = pipeline.lift(labelling.to_array(), projection, outline)
    expected = estimate_markers(body.points, rng=4, method="skeleton")
    np.testing.assert_array_equal(prepared.frame.to_input(lifted.points), expected.to_array())


def test_kmeans_is_a_segmenter(body):
    kmeans = KMeans(n_clusters=22, n_init=1)
    markers, stages = estimate_markers(
        body.points, rng=0, segmenter=kmeans, return_stages=True, method="skeleton"
    )
    assert stages.segmentation.centres.shape == (22, 2)
    assert stages.segmentation.links.shape == (0, 2)
    assert kmeans.get_params()["random_state"] is None  # cloned, not changed
    again = estimate_markers(body.points, rng=0, segmenter=kmeans, method="skeleton")
    np.testing.assert_array_equal(markers.to_array(), again.to_array())
    errors = marker_errors(markers, body.truth)
    assert np.all(errors < 60.0), dict(zip(MARKER_NAMES, errors.round(1)))
    # the thesis' rules take the arm joints from the segmenter's centres
    thesis = estimate_markers(
        body.points, rng=0, segmenter=kmeans, rules="thesis", method="skeleton"
    )
    assert np.median(marker_errors(thesis, body.truth)) < 100.0


def test_any_object_with_centres_is_a_segmenter(body):
    class Grid:
        """Centres on a fixed grid over the points: no get_params, no seed."""

        def fit(self, points):
            lo, hi = points.min(axis=0), points.max(axis=0)
            g = np.stack(np.meshgrid(*np.linspace(lo, hi, 6).T), axis=-1).reshape(-1, 2)
            self.cluster_centers_ = g
            return self

    _, stages = estimate_markers(
        body.points, rng=0, segmenter=Grid(), return_stages=True, method="skeleton"
    )
    assert stages.segmentation.centres.shape == (36, 2)
    with pytest.raises(InputError, match="cluster_centers_ or nodes_"):
        estimate_markers(body.points, rng=0, segmenter=StandardScaler(), method="skeleton")
    with pytest.raises(InputError, match="fit"):
        estimate_markers(body.points, rng=0, segmenter="kmeans", method="skeleton")


def test_the_label_stage_refuses_fewer_than_three_body_parts():
    # a pole's skeleton: one line from the floor to the top, only a "head"
    line = np.column_stack([np.linspace(0.0, 1.0, 201), np.zeros(201)])
    graph = SkeletonGraph(line, np.column_stack([np.arange(200), np.arange(1, 201)]))
    outline = pipeline.Hull(*(shapely.box(0.0, -0.05, 1.0, 0.05),) * 2)
    centres = line[::10]
    keep = np.ones(len(centres), dtype=bool)
    segmentation = pipeline.Segmentation(centres, np.zeros((0, 2), int), keep, np.zeros(0, bool))
    with pytest.raises(NotAHumanScanError, match="CAESAR pose.*got only head: limbs end at"):
        pipeline.label(segmentation, graph, outline)
