"""geomark.fit: the anny body fitted to a scan, and the differentiable pose it needs.

Needs the synth extra (torch, anny): one synthetic subject of the "report"
population is made once for the module and fitted with few iterations.
"""

from __future__ import annotations

import dataclasses
import sys

import anny  # noqa: F401  the synth extra, installed by `make test`: fail, don't skip, without it
import numpy as np
import pytest
import torch

import geomark.synth as synth
from geomark.errors import InputError, MissingExtraError, NotAHumanScanError
from geomark.estimate import METHODS, estimate_markers
from geomark.fit import (
    FLAG_FIT_RESIDUAL,
    RESIDUAL_LIMIT,
    Fit,
    fit_body,
    fit_flags,
    is_front_view,
    vertex_normals,
)
from geomark.markers import MARKER_NAMES
from geomark.synth.body import (
    Pose,
    body_model,
    one_torch_thread,
    pose_angles,
    posed_model,
    shape_tensors,
)
from geomark.synth.yardstick import population_spec

#: Few iterations keep the module fast; the full fit (the preset) is measured
#: by benchmarks/bench_estimate.py --methods geomark,fit and in docs/fit.md.
QUICK = {"max_iter": 20, "n_points": 1500, "n_body": 800}


@pytest.fixture(scope="module")
def subject():
    """A "report" subject: a perturbed pose and the population's shape jitter."""
    return synth.make_subject(
        21, site="north_america", pose_range="report", shape=population_spec("report")
    )


@pytest.fixture(scope="module")
def scan(subject):
    return synth.make_scan(subject, rng=1).points


@pytest.fixture(scope="module")
def fitted(scan):
    return Fit(random_state=3, **QUICK).fit(scan)


def _error(markers, subject):
    """Mean 3-D distance of 13 markers to the subject's truth, mm."""
    return float(np.linalg.norm(markers - subject.truth().to_array(), axis=1).mean())


def test_fit_lands_near_the_truth_and_beats_its_start(fitted, subject):
    error = _error(fitted.markers_.to_array(), subject)
    start = fitted.stages_.start
    assert start is not None  # the geomark method took this scan apart
    assert error < 8.0
    # the start is the geomark method's estimate: the fit must improve on it clearly
    assert error < 0.5 * _error(start, subject)
    # and the fitted body follows the scan closely
    assert fitted.stages_.fit.residual < 4.0
    assert fitted.stages_.fit.cost[-1] < 0.2 * fitted.stages_.fit.cost[0]


def test_fit_recovers_the_pose(fitted, subject):
    pose = fitted.stages_.fit.pose
    truth = subject.pose
    assert abs(pose["feet_apart"] - truth.feet_apart) < 15.0
    assert abs(pose["head_tilt"] - truth.head_tilt) < 6.0
    for k, side in enumerate(("left", "right")):
        assert abs(pose[f"abduction_{side}"] - truth.arm_abduction[k]) < 3.0
        assert abs(pose[f"flexion_{side}"] - truth.elbow_flexion[k]) < 6.0


def test_markers_are_in_the_input_frame(scan, subject):
    # a scan in metres, turned about the vertical: the markers come back in its frame
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = (scan @ turn.T) / 1000.0
    markers = estimate_markers(moved, method="fit", rng=3, **QUICK)
    assert markers.units == "m"
    back = (markers.to_array() * 1000.0) @ turn
    assert _error(back, subject) < 15.0


def test_a_misleading_start_is_recovered_from(fitted, subject):
    # the start's markers 0.8 m to the side: the body starts beside the scan,
    # does not follow it, and the fit tries again from the CAESAR pose
    prepared = fitted.stages_.prepared
    start = fitted.stages_.start + [800.0, 0.0, 0.0]
    quicker = {"max_iter": 12, "n_points": 1000, "n_body": 500}
    refit = fit_body(prepared.points, start, stature=prepared.stature, rng=3, **quicker)
    caesar = fit_body(prepared.points, None, stature=prepared.stature, rng=3, **quicker)
    assert np.array_equal(refit.points, caesar.points)  # the second try was kept
    assert refit.residual <= RESIDUAL_LIMIT
    assert _error(prepared.frame.to_input(refit.points), subject) < 60.0


def test_same_seed_same_markers(scan):
    quick = {"max_iter": 2, "n_points": 600, "n_body": 300}
    a = Fit(random_state=5, **quick).fit(scan).markers_.to_array()
    b = Fit(random_state=np.random.default_rng(5), **quick).fit(scan).markers_.to_array()
    c = Fit(random_state=5, **quick).fit(scan).markers_.to_array()
    assert np.array_equal(a, c)
    assert np.array_equal(a, b)  # an int seed and a Generator of that seed agree


def test_large_residual_flags_every_marker(fitted):
    worse = dataclasses.replace(fitted.stages_.fit, residual=RESIDUAL_LIMIT + 1.0)
    flags = fit_flags(worse)
    assert all(FLAG_FIT_RESIDUAL in flags[name] for name in MARKER_NAMES)
    assert not any(FLAG_FIT_RESIDUAL in f for f in fit_flags(fitted.stages_.fit).values())


def test_front_view_is_told_from_a_whole_body_scan(subject, scan):
    flash = synth.make_scan(subject, scanner="flash", rng=1).points
    stature = subject.body.stature
    assert is_front_view(flash, stature)
    assert not is_front_view(scan, stature)


def test_not_a_person_is_a_one_line_error():
    box = np.random.default_rng(0).uniform(0.0, 400.0, (5000, 3))
    with pytest.raises((NotAHumanScanError, InputError)) as info:
        estimate_markers(box, method="fit", rng=0, **QUICK)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("name, value", [("n_points", 0), ("max_iter", -1), ("n_body", 1.5)])
def test_bad_parameters_are_one_line_errors(scan, name, value):
    with pytest.raises(InputError) as info:
        Fit(**{name: value}).fit(scan)
    assert name in str(info.value) and "\n" not in str(info.value)


def test_without_the_extra_a_one_line_error(scan, monkeypatch):
    # None in sys.modules makes the import fail, as an absent package would
    monkeypatch.setitem(sys.modules, "anny", None)
    with pytest.raises(MissingExtraError) as info:
        estimate_markers(scan, method="fit", rng=0)
    assert "geomark[synth]" in str(info.value) and "\n" not in str(info.value)


def test_fit_is_registered():
    assert METHODS["fit"].estimator is Fit


def test_vertex_normals_match_trimeshs_area_weighted_normals():
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2)
    vertices = mesh.vertices * [1.0, 2.0, 0.5]  # an ellipsoid: faces of unequal area
    a, b, c = (vertices[mesh.faces[:, i]] for i in range(3))
    # trimesh's sum of the faces' normals at each vertex, weighted by their area
    reference = trimesh.geometry.mean_vertex_normals(
        len(vertices), mesh.faces, np.cross(b - a, c - a)
    )
    assert np.allclose(vertex_normals(vertices, mesh.faces), reference, atol=1e-9)


def test_vertex_normals_point_out_of_a_closed_body(subject):
    body = subject.body
    normals = vertex_normals(body.vertices, body.faces)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    # at the trunk's mid height the normals point away from the body's axis
    z = body.vertices[:, 2]
    ring = (z > 0.55 * body.stature) & (z < 0.6 * body.stature)
    ring &= np.abs(body.vertices[:, 0]) < 100.0
    centre = np.median(body.vertices[ring], axis=0)
    outward = ((body.vertices[ring] - centre)[:, :2] * normals[ring][:, :2]).sum(1)
    assert np.mean(outward > 0) > 0.9


# --- the differentiable pose of geomark.synth.body --------------------------

POSES = [
    Pose(),
    Pose(
        feet_apart=150.0,
        arm_abduction=(40.0, 12.0),
        elbow_flexion=(30.0, 5.0),
        yaw=3.0,
        shoulder_elevation=(6.0, 2.0),
        head_tilt=10.0,
        head_turn=-15.0,
        lean=2.0,
        protraction=(12.0, 4.0),
    ),
]


def test_pose_angles_give_the_vertices_of_the_poses():
    model = body_model()
    phen, local = shape_tensors({"gender": 0.2, "height": 0.7}, {"hip-trans-out": 0.3})
    with torch.no_grad(), one_torch_thread():
        for pose in POSES:
            direct = posed_model(model, phen, local, [pose])
            angles = posed_model(model, phen, local, pose_angles([pose]))
            assert torch.equal(direct["vertices"], angles["vertices"])
            assert torch.equal(direct["joints"], angles["joints"])
        # a batch of two poses, one body shape each, as from the list
        both = posed_model(model, phen.expand(2, -1), local.expand(2, -1), pose_angles(POSES))
        one = posed_model(model, phen, local, [POSES[1]])
        assert torch.equal(both["vertices"][1], one["vertices"][0])


def test_the_fits_forward_pass_is_posed_models():
    # the fit's own forward pass (sparse skinning, one blend per shape)
    # against the reference one, for two parameter rows and a vertex subset
    from geomark.fit import _fit_model

    model = _fit_model(body_model())
    rng = np.random.default_rng(4)
    x = rng.normal(0.0, 0.3, (2, model.n_params))
    x[:, model.shift_at :] = [[0.01, -0.02, 0.9], [0.0, 0.03, 0.95]]
    subset = np.arange(0, model.n_vertices, 11)
    with torch.no_grad(), one_torch_thread():
        xt = torch.as_tensor(x)
        phen, local = model.shape(xt)
        reference = posed_model(model.model, phen, local, model.angles(xt))["vertices"].numpy()
    expected = reference * 1000.0 + x[:, None, model.shift_at :] * 1000.0
    with torch.no_grad(), one_torch_thread():
        np.testing.assert_allclose(model.vertices(x), expected, atol=1e-6)
        np.testing.assert_allclose(model.vertices(x, subset), expected[:, subset], atol=1e-6)


def test_pose_is_differentiable():
    model = body_model()
    phen, local = shape_tensors({})
    angles = pose_angles([POSES[1]])
    leaves = [angles["yaw"], angles["feet_half"], *angles["abduction"], *angles["flexion"]]
    for leaf in leaves:
        leaf.requires_grad_(True)
    with one_torch_thread():
        out = posed_model(model, phen, local, angles, vertex_subset=np.arange(0, 13000, 7))
        out["vertices"].sum().backward()
    grads = [leaf.grad for leaf in leaves]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert all(float(g.abs().sum()) > 0 for g in grads)


def test_pose_angles_of_the_wrong_shape_are_refused():
    model = body_model()
    phen, local = shape_tensors({})
    angles = pose_angles(POSES) | {"yaw": torch.zeros(3, dtype=torch.float64)}
    with pytest.raises(InputError, match="pose angles"):
        posed_model(model, phen.expand(2, -1), local.expand(2, -1), angles)
