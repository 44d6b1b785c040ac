import json

import numpy as np
import pytest
from generic import SAMPLES, rotation_z
from scipy.spatial import cKDTree

from geomark import NotAHumanScanError, Scan, prepare_scan, read_scan
from geomark.preprocess import (
    density_outlier_mask,
    detect_units,
    ransac_plane,
    statistical_outlier_mask,
    voxel_downsample_mask,
)
from geomark.synth.procedural import make_body


@pytest.fixture(scope="module")
def body():
    return make_body(40_000, rng=0)


@pytest.mark.parametrize(("scale", "units"), [(1.0, "mm"), (0.1, "cm"), (1e-3, "m")])
def test_units_are_detected_from_the_stature(body, scale, units):
    assert detect_units(body.points * scale) == units
    prepared = prepare_scan(body.points * scale, rng=0)
    assert prepared.units == units
    assert prepared.stature == pytest.approx(body.stature, abs=5.0)


@pytest.mark.parametrize("yaw", [0.0, 35.0, 70.0, 180.0, -120.0])
def test_orientation_about_the_vertical_is_found(body, yaw):
    rot = rotation_z(yaw)
    prepared = prepare_scan(body.points @ rot.T, rng=0)
    # the CAESAR left axis, written in input coordinates, is the turned +x
    np.testing.assert_allclose(prepared.frame.rotation[0], rot[:, 0], atol=0.05)
    np.testing.assert_allclose(prepared.frame.up, [0, 0, 1], atol=1e-9)
    assert prepared.confidence > 0.5


@pytest.mark.parametrize(
    "rot",
    [
        np.diag([1.0, -1.0, -1.0]),  # upside down
        np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # lying on its back... or front
        np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),  # lying on its side
    ],
)
def test_any_orientation_is_normalised_and_inverted(body, rot):
    points = body.points @ rot.T
    prepared = prepare_scan(points, rng=0)
    # rows of the rotation are the CAESAR axes in input coordinates: rot.T
    np.testing.assert_allclose(prepared.frame.rotation, rot.T, atol=0.05)
    # the frame maps the input to the prepared points and back exactly
    np.testing.assert_allclose(
        prepared.frame.to_input(prepared.frame.to_caesar(points)), points, atol=1e-9
    )
    truth_caesar = prepared.frame.to_caesar(body.truth.to_array() @ rot.T)
    # feet on the floor (ankles ~ 7 cm up), subject's left at +x
    assert 30 < truth_caesar[-1, 2] < 150
    assert truth_caesar[1, 0] > 100 > -100 > truth_caesar[2, 0]


def test_platform_is_removed_and_floor_is_its_top():
    with_platform = make_body(40_000, platform=True, rng=1)
    prepared = prepare_scan(with_platform.points, rng=0)
    assert prepared.removed["platform"] >= (with_platform.parts == "platform").sum() * 0.95
    assert abs(prepared.points[:, 2].min()) < 15.0
    assert prepared.stature == pytest.approx(with_platform.stature, abs=5.0)


def test_known_platform_height_cuts_below_it(body):
    lifted = body.points + [0.0, 0.0, -996.0]
    prepared = prepare_scan(lifted, remove_platform="north_america", rng=0)
    assert prepared.stature == pytest.approx(body.stature, abs=5.0)
    assert prepared.points[:, 2].min() >= 0.0


def test_density_filter_agrees_with_open3d_statistical_filter():
    noisy = make_body(60_000, noise=3.0, outliers=0.01, rng=2)
    is_outlier = noisy.parts == "noise"
    ours, reference = density_outlier_mask(noisy.points), statistical_outlier_mask(noisy.points)
    # both keep the body and drop the stray returns far from it
    assert ours[~is_outlier].mean() > 0.999 and reference[~is_outlier].mean() > 0.999
    gap, _ = cKDTree(noisy.points[~is_outlier]).query(noisy.points[is_outlier])
    far = np.flatnonzero(is_outlier)[gap > 60.0]
    assert len(far) > 100
    assert (~ours[far]).mean() > 0.95 and (~reference[far]).mean() > 0.95
    assert (ours == reference).mean() > 0.99


def test_density_filter_counts_the_same_on_a_grid_made_huge_by_a_far_point(body):
    # a stray return 1 km above the head makes the voxel grid too large for a
    # dense table of cells: the counts then come from sorting, and the body's
    # points must keep the same verdicts (the grid's corner does not move)
    far = np.vstack([body.points, body.points.max(axis=0) + [0.0, 0.0, 1e6]])
    mask, far_mask = (
        density_outlier_mask(body.points, cell=12.0),
        density_outlier_mask(far, cell=12.0),
    )
    assert np.array_equal(far_mask[:-1], mask) and not far_mask[-1]
    # and the verdicts are those of counting the 27 voxels around each point by brute force
    cells = np.floor((body.points - body.points.min(axis=0)) / 12.0).astype(np.int64)
    some = np.random.default_rng(0).choice(len(cells), 300, replace=False)
    counts = [(np.abs(cells - cells[i]).max(axis=1) <= 1).sum() - 1 for i in some]
    assert np.array_equal(mask[some], np.array(counts) >= 4)


def test_voxel_downsampling_keeps_one_real_point_per_voxel(body):
    keep = voxel_downsample_mask(body.points, 20.0)
    kept = body.points[keep]
    cells = np.floor((kept - body.points.min(axis=0)) / 20.0)
    assert len(np.unique(cells, axis=0)) == len(kept) < len(body.points)
    all_cells = np.floor((body.points - body.points.min(axis=0)) / 20.0)
    assert len(np.unique(all_cells, axis=0)) == len(kept)


def test_preparation_is_deterministic(body):
    points = make_body(20_000, platform=True, noise=2.0, rng=5).points
    a, b = prepare_scan(points, rng=7), prepare_scan(points, rng=7)
    np.testing.assert_array_equal(a.points, b.points)


def test_scan_units_are_used(body):
    prepared = prepare_scan(Scan(body.points / 10.0, units="cm"), rng=0)
    assert prepared.units == "cm" and prepared.frame.scale == 10.0


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda r: r.uniform(-500, 500, size=(5000, 3)), "longer than it is broad"),
        (lambda r: np.c_[r.uniform(0, [1700, 600], (5000, 2)), np.zeros(5000)], "depth"),
        (lambda r: r.normal(size=(5000, 3)) * [1e-4, 1e-4, 1.7e-3], "0.8–2.5 m"),
        (lambda r: r.normal(size=(500, 3)) * 500, "at least 1000"),
        (lambda r: np.full((5000, 3), 7.0), "all at one position"),
        (lambda r: r.normal(size=(5000, 3)) * [1e299, 1e299, 1e300], "no unit makes that"),
        (lambda r: r.normal(size=(5000, 3)) * [1e5, 1e5, 1e6], "a building"),
    ],
    ids=["cube", "plane", "kilometres", "too_few", "one_point", "astronomical", "building"],
)
def test_clouds_that_are_not_people_are_refused(make, match):
    with pytest.raises(NotAHumanScanError, match=match):
        prepare_scan(make(np.random.default_rng(0)))


@pytest.mark.parametrize("stem", ["subject_000", "subject_002", "subject_004"])
def test_shipped_scans_are_prepared(stem):
    # subject_002 stands on a platform whose side walls the scanner sees
    # better than its top; subject_004 lacks a hand
    subject = json.loads((SAMPLES / f"{stem}.json").read_text())
    prepared = prepare_scan(read_scan(SAMPLES / f"{stem}.ply"), rng=0)
    np.testing.assert_allclose(prepared.frame.rotation, np.eye(3), atol=1e-9)
    # the scanner sees little of the top of the head: up to ~15 mm short
    assert -20.0 < prepared.stature - subject["stature"] < 5.0
    assert prepared.points[:, 2].min() > -5.0
    floor = subject["frame"].get("floor", 0.0)
    assert prepared.frame.to_dict()["floor"] == pytest.approx(floor, abs=15.0)


def test_ransac_plane_agrees_with_open3d_segment_plane():
    import open3d as o3d

    rng = np.random.default_rng(4)
    normal = np.array([0.05, -0.03, 1.0]) / np.linalg.norm([0.05, -0.03, 1.0])
    flat = rng.uniform(-400, 400, (3000, 2))
    plane = np.c_[flat, -(normal[0] * flat[:, 0] + normal[1] * flat[:, 1]) / normal[2] + 25.0]
    plane += rng.normal(scale=2.0, size=plane.shape)
    clutter = rng.uniform([-400, -400, 30], [400, 400, 300], (2000, 3))
    points = np.concatenate([plane, clutter])
    ours, inliers = ransac_plane(points, threshold=8.0, rng=0)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    theirs, theirs_inliers = cloud.segment_plane(
        distance_threshold=8.0, ransac_n=3, num_iterations=300
    )
    theirs = np.asarray(theirs) * np.sign(theirs[2])
    ours = ours * np.sign(ours[2])
    np.testing.assert_allclose(ours[:3], normal, atol=0.01)
    np.testing.assert_allclose(ours[:3], theirs[:3], atol=0.01)
    assert ours[3] == pytest.approx(theirs[3], abs=3.0)
    assert abs(len(inliers) - len(theirs_inliers)) < 0.02 * len(plane)
    assert (inliers < len(plane)).mean() > 0.95  # the inliers are the plane's points
    again, _ = ransac_plane(points, threshold=8.0, rng=0)
    np.testing.assert_array_equal(again * np.sign(again[2]), ours)


def test_voxel_downsampling_agrees_with_open3d(body):
    import open3d as o3d

    keep = voxel_downsample_mask(body.points, 10.0)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(body.points))
    centroids = np.asarray(cloud.voxel_down_sample(10.0).points)
    # Open3D keeps one centroid per voxel on a grid shifted by half a voxel:
    # about as many voxels, each centroid within a voxel's diagonal of a kept point
    assert abs(keep.sum() - len(centroids)) < 0.1 * len(centroids)
    gap, _ = cKDTree(body.points[keep]).query(centroids)
    assert gap.max() < 10.0 * np.sqrt(3.0)


def test_platform_search_finds_the_same_floor_with_open3d_segment_plane(monkeypatch):
    # the pipeline's own RANSAC against Open3D's, both peeling the planes of
    # subject_002's platform (seen by its side walls) the same way
    import open3d as o3d

    from geomark import preprocess

    points = read_scan(SAMPLES / "subject_002.ply").points[::2]
    up = np.array([0.0, 0.0, 1.0])
    ours = preprocess.find_floor(points, up, rng=0)

    def segment_plane(pts, *, threshold, rng):
        o3d.utility.random.seed(0)
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        model, inliers = cloud.segment_plane(threshold, 3, 300)
        return np.asarray(model), np.asarray(inliers)

    monkeypatch.setattr(preprocess, "ransac_plane", segment_plane)
    theirs = preprocess.find_floor(points, up, rng=0)
    assert ours[0] == pytest.approx(-1000.0, abs=3.0)
    assert ours[0] == pytest.approx(theirs[0], abs=1.0)
    assert (ours[1] == theirs[1]).mean() > 0.999


def test_a_stray_return_far_away_is_dropped_without_overflowing_the_voxel_keys():
    rng = np.random.default_rng(3)
    body = rng.normal(0.0, 200.0, size=(4000, 3))
    # far beyond the body (the grid starts at the body's lowest corner either way)
    far = np.vstack([body, [[1e11, 1e11, 0.0], [5e10, 0.0, 1e11]]])
    with np.errstate(all="raise"):
        kept = density_outlier_mask(far, cell=20.0)
        voxels = voxel_downsample_mask(far, 20.0)
    # the body's points are judged as without the strays, and the strays dropped
    np.testing.assert_array_equal(kept[:-2], density_outlier_mask(body, cell=20.0))
    assert not kept[-2:].any()
    np.testing.assert_array_equal(voxels[:-2], voxel_downsample_mask(body, 20.0))
    assert voxels[-2:].all()  # each alone in its voxel
