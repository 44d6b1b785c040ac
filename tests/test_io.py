import json

import numpy as np
import pytest
import trimesh
from generic import SAMPLES, constructed_landmarks

from geomark import MARKER_NAMES, MarkerSet, read_landmarks, read_markers, read_scan, write_markers
from geomark.io import (
    Landmarks,
    canonical_landmark_name,
    parse_landmarks,
    write_landmarks,
    write_ply,
)


@pytest.fixture
def cloud():
    return np.random.default_rng(3).normal(scale=[200, 100, 500], size=(1500, 3))


@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip(tmp_path, cloud, binary):
    path = write_ply(tmp_path / "c.ply", cloud, binary=binary)
    scan = read_scan(path)
    np.testing.assert_allclose(scan.points, cloud, atol=1e-3)
    assert scan.name == "c.ply" and scan.metadata["vertex_count"] == len(cloud)


def test_pcd_is_read(tmp_path, cloud):
    import open3d as o3d

    o3d.io.write_point_cloud(
        str(tmp_path / "c.pcd"), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
    )
    np.testing.assert_allclose(read_scan(tmp_path / "c.pcd").points, cloud, atol=1e-6)


@pytest.mark.parametrize(
    ("suffix", "sep", "header"),
    [
        (".xyz", " ", ""),
        (".txt", "\t", ""),
        (".csv", ",", "x,y,z,intensity\n"),
        (".pts", " ", "COUNT\n"),
    ],
)
def test_text_clouds(tmp_path, cloud, suffix, sep, header):
    rows = "\n".join(sep.join(f"{v:.6f}" for v in (*p, 7.0)) for p in cloud)
    if header == "COUNT\n":
        header = f"{len(cloud)}\n"
    (tmp_path / f"c{suffix}").write_text(header + rows + "\n")
    np.testing.assert_allclose(read_scan(tmp_path / f"c{suffix}").points, cloud, atol=1e-5)


def test_numpy_clouds(tmp_path, cloud):
    np.save(tmp_path / "c.npy", cloud)
    np.savez(tmp_path / "c.npz", points=cloud, other=np.zeros(3))
    np.testing.assert_array_equal(read_scan(tmp_path / "c.npy").points, cloud)
    np.testing.assert_array_equal(read_scan(tmp_path / "c.npz").points, cloud)


@pytest.mark.parametrize("suffix", [".obj", ".off", ".stl", ".ply"])
def test_meshes_give_vertices_or_surface_samples(tmp_path, suffix):
    mesh = trimesh.creation.box(extents=[400.0, 300.0, 1700.0])
    mesh.export(tmp_path / f"box{suffix}")
    vertices = read_scan(tmp_path / f"box{suffix}").points
    assert len(np.unique(vertices.round(6), axis=0)) == 8
    sampled = read_scan(tmp_path / f"box{suffix}", sample_surface=5000, rng=1)
    assert len(sampled) == 5000
    # every sample lies on the box's surface: on at least one face plane
    half = np.array([200.0, 150.0, 850.0])
    on_face = np.isclose(np.abs(sampled.points), half, atol=1e-6).any(axis=1)
    assert on_face.all() and (np.abs(sampled.points) <= half + 1e-6).all()
    again = read_scan(tmp_path / f"box{suffix}", sample_surface=5000, rng=1)
    np.testing.assert_array_equal(sampled.points, again.points)


def test_landmark_round_trip_with_missing(tmp_path):
    points, _ = constructed_landmarks()
    path = write_landmarks(
        tmp_path / "s.lnd", Landmarks(points, missing=["Sellion"]), subject_id="S1"
    )
    back = read_landmarks(path)
    assert back.subject_id == "S1"
    assert back.missing == ["Sellion"]
    assert set(back.points) == set(points)
    for name, xyz in points.items():
        np.testing.assert_allclose(back.points[name], xyz, atol=1e-3)


def test_landmark_names_are_normalised():
    text = (
        "SUBJECT_ID = 42\nSTD_LAND = 3\nAUX =\n"
        "  1 0  12 0.0 1.0 2.0 3.0 Rt. Femoral Lateral Epic   \n"
        "  2 0  13 0.0 4.0 5.0 6.0 lt femoral medial epicn\n"
        "  3 0 -999 0.0 -999 -999 -999 Rt. Acromion\n"
        "END =\n"
    )
    lm = parse_landmarks(text)
    assert lm.subject_id == "42"
    assert set(lm.points) == {"Rt. Femoral Lateral Epicn", "Lt. Femoral Medial Epicn"}
    assert lm.missing == ["Rt. Acromion"]
    assert canonical_landmark_name("Right Tragion") == "Rt. Tragion"
    # too short to be sure of: left as written
    assert canonical_landmark_name("Rt.") == "Rt."


@pytest.mark.parametrize("suffix", [".json", ".csv"])
def test_marker_round_trip(tmp_path, suffix):
    arr = np.arange(39, dtype=float).reshape(13, 3) * 10.5
    flags = {"left_wrist": ["inferred"], "head": ["outside_hull", "depth_fallback"]}
    ms = MarkerSet.from_array(arr, flags=flags, method="maier2011", scan="s.ply")
    back = read_markers(write_markers(tmp_path / f"m{suffix}", ms))
    np.testing.assert_allclose(back.to_array(), arr, atol=1e-3)
    assert back.flags["left_wrist"] == ["inferred"] and back.flags["head"] == flags["head"]


def test_marker_json_follows_the_contract():
    ms = MarkerSet.from_array(np.ones((13, 3)), method="truth", scan="x", seconds=0.5)
    ms.markers["head"][:] = np.nan
    data = json.loads(ms.to_json())
    assert set(data) == {"scan", "units", "method", "markers", "flags", "frame", "seconds"}
    assert list(data["markers"]) == list(MARKER_NAMES)
    assert data["markers"]["head"] == [None, None, None]
    assert np.isnan(MarkerSet.from_dict(data)["head"]).all()


@pytest.mark.parametrize("fmt", ["ply-binary", "ply-ascii", "pcd-binary", "pcd-ascii"])
def test_own_readers_agree_with_open3d_the_reference(tmp_path, fmt):
    # geomark parses PLY and PCD itself (to check counts against data, which
    # Open3D does not); on valid files Open3D's reading is the reference
    import open3d as o3d

    sample = read_scan(SAMPLES / "subject_003.ply").points[::7]
    suffix, encoding = fmt.split("-")
    path = tmp_path / f"s.{suffix}"
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sample))
    o3d.io.write_point_cloud(str(path), cloud, write_ascii=encoding == "ascii")
    reference = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    np.testing.assert_array_equal(read_scan(path).points, reference)
