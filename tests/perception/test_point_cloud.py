"""Tests of regrasp_exec.perception.point_cloud: loading, scans, lattice, outliers, bounding box, object model."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from regrasp_exec.exceptions import CloudError, RegraspError
from regrasp_exec.perception import point_cloud as pc
from regrasp_exec.plan.parse import ObjectSpec, PoseSpec, ScanSpec

REPO = Path(__file__).resolve().parents[2]
RITZ = REPO / "plans" / "data" / "ritz_scan.ply"


def pose(xyz, yaw_deg=0.0, rpy_deg=None) -> np.ndarray:
    rpy = np.radians(rpy_deg) if rpy_deg is not None else (0.0, 0.0, np.radians(yaw_deg))
    return PoseSpec(xyz=tuple(xyz), rpy=tuple(rpy)).matrix()


def rng_points(n=200, seed=0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 3))


def assert_frame(M: np.ndarray) -> None:
    R = M[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-12)


def yaw_of(M: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(M[1, 0], M[0, 0])))


# ------------------------------------------------------------------------------ loading


def test_load_npy_and_xyz(tmp_path):
    pts = rng_points()
    np.save(tmp_path / "c.npy", pts)
    np.savetxt(tmp_path / "c.xyz", np.hstack([pts, np.ones((len(pts), 3))]))  # extra columns
    np.testing.assert_array_equal(pc.load_cloud(tmp_path / "c.npy"), pts)
    np.testing.assert_allclose(pc.load_cloud(tmp_path / "c.xyz"), pts, atol=1e-15)


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
@pytest.mark.parametrize("ascii_", [False, True])
def test_load_ply_pcd(tmp_path, suffix, ascii_):
    import open3d as o3d

    pts = rng_points()
    path = tmp_path / f"c{suffix}"
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    assert o3d.io.write_point_cloud(str(path), cloud, write_ascii=ascii_)
    out = pc.load_cloud(path)
    assert out.shape == (len(pts), 3) and out.dtype == np.float64
    np.testing.assert_allclose(out, pts, atol=1e-6)


def test_load_float32_ply_written_by_make_scan(tmp_path):
    make_scan = _make_scan_module()
    pts = rng_points().astype(np.float32)
    make_scan.write_ply(tmp_path / "s.ply", pts)
    np.testing.assert_array_equal(pc.load_cloud(tmp_path / "s.ply"), pts.astype(float))


def _write(tmp_path: Path, name: str, content) -> Path:
    path = tmp_path / name
    if isinstance(content, np.ndarray):
        np.save(path, content)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


PLY_HEADER = "ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"


@pytest.mark.parametrize(
    "name, content, expected",
    [
        ("missing.ply", None, "an existing cloud file"),
        ("c.stl", "solid x\n", "ending in one of"),
        ("garbage.ply", b"\x00\x01garbage", "readable .ply"),
        ("garbage.pcd", b"\x00\x01garbage", "readable, non-empty .pcd"),
        ("empty.ply", PLY_HEADER.format(n=0), "non-empty"),
        ("nan.ply", PLY_HEADER.format(n=2) + "nan 2 3\nnan 1 2\n", "finite"),
        ("empty.xyz", "", "non-empty"),
        ("text.xyz", "1 2 3\na b c\n", "rows of numbers"),
        ("ragged.xyz", "1 2 3\n4 5\n", "rows of numbers"),
        ("inf.xyz", "1 2 inf\ninf 0 0\n", "finite"),
        ("two.xyz", "1 2\n3 4\n", "(N, 3)"),
        ("flat.npy", np.arange(6.0), "(N, 3)"),
        ("two.npy", np.zeros((5, 2)), "(N, 3)"),
        ("empty.npy", np.zeros((0, 3)), "non-empty"),
        ("nan.npy", np.array([[np.nan, 0, 0], [np.nan, 0, 0]]), "finite"),
        ("str.npy", np.array([["a", "b", "c"]]), "numeric"),
        ("notnpy.npy", b"not an npy file", "readable .npy"),
    ],
)
def test_load_errors(tmp_path, name, content, expected):
    path = tmp_path / name if content is None else _write(tmp_path, name, content)
    with pytest.raises(CloudError) as info:
        pc.load_cloud(path, key_path="object.cloud")
    err = info.value
    assert isinstance(err, RegraspError)
    assert err.file == str(path) and err.key_path == "object.cloud"
    assert expected in err.expected
    assert str(err).startswith(f"{path}: object.cloud: ")


@pytest.mark.parametrize("name", ["c.ply", "c.npy", "c.xyz", "organized.npy"])
def test_load_drops_non_finite_points(tmp_path, name):
    pts = rng_points(12)
    pts[[1, 5], 0] = np.nan
    pts[7, 2] = np.inf
    path = tmp_path / name
    if name == "c.ply":  # binary, as open3d writes it
        import open3d as o3d

        o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))
    elif name == "c.xyz":
        np.savetxt(path, pts, fmt="%.17g")
    else:
        np.save(path, pts.reshape(3, 4, 3) if name.startswith("organized") else pts)
    assert len(pc.read_cloud(path)) == 12
    good = np.delete(pts, [1, 5, 7], axis=0)
    np.testing.assert_allclose(pc.load_cloud(path), good, atol=1e-6)


def test_load_error_names_the_given_key_path(tmp_path):
    with pytest.raises(CloudError, match=r": objects\[1\]\.cloud: "):
        pc.load_cloud(tmp_path / "none.npy", key_path="objects[1].cloud")


# ----------------------------------------------------------------- hull and rotating calipers


def test_convex_hull_2d_contains_points_ccw():
    xy = np.random.default_rng(3).normal(size=(300, 2))
    hull = pc.convex_hull_2d(xy)
    assert len(hull) >= 3
    # every hull vertex is an input point
    assert all(np.any(np.all(xy == v, axis=1)) for v in hull)
    # counter-clockwise and every point on the inner side of every edge
    edges = np.roll(hull, -1, axis=0) - hull
    rel = xy[None, :, :] - hull[:, None, :]
    cross = edges[:, None, 0] * rel[..., 1] - edges[:, None, 1] * rel[..., 0]
    assert cross.min() >= -1e-12
    signed_area = 0.5 * np.sum(
        hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1]
    )
    assert signed_area > 0


def test_convex_hull_2d_drops_collinear_and_duplicate_points():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0], [1, 0.5], [0, 0], [0.5, 0.5]])
    hull = pc.convex_hull_2d(square)
    assert len(hull) == 4
    assert {tuple(v) for v in hull} == {(0, 0), (1, 0), (1, 1), (0, 1)}


def _brute_force_area(xy: np.ndarray, n_angles: int) -> float:
    theta = np.linspace(0.0, np.pi / 2, n_angles, endpoint=False)
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    n = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    pu, pn = xy @ u.T, xy @ n.T
    return float(np.min(np.ptp(pu, axis=0) * np.ptp(pn, axis=0)))


def _edge_enumeration_area(xy: np.ndarray) -> float:
    hull = pc.convex_hull_2d(xy)
    e = np.roll(hull, -1, axis=0) - hull
    u = e / np.linalg.norm(e, axis=1, keepdims=True)
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    return float(np.min(np.ptp(hull @ u.T, axis=0) * np.ptp(hull @ n.T, axis=0)))


@pytest.mark.parametrize("seed", range(8))
def test_min_area_rectangle_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 60))
    xy = rng.normal(size=(n, 2)) * rng.uniform(0.2, 2.0, 2) + rng.normal(size=2)
    centre, u, sides, area = pc.min_area_rectangle(xy)
    assert np.linalg.norm(u) == pytest.approx(1.0)
    assert area == pytest.approx(sides[0] * sides[1])
    # the rectangle contains every point
    n_ = np.array([-u[1], u[0]])
    rel = xy - centre
    assert np.all(np.abs(rel @ u) <= sides[0] / 2 + 1e-9)
    assert np.all(np.abs(rel @ n_) <= sides[1] / 2 + 1e-9)
    # optimal: equal to the exhaustive search over hull edges, and no sampled angle does better
    assert area == pytest.approx(_edge_enumeration_area(xy), rel=1e-9)
    brute = _brute_force_area(xy, 20000)
    assert area <= brute + 1e-12
    assert brute <= area * (1 + 1e-3)


def test_min_area_rectangle_of_a_rotated_rectangle():
    a = np.radians(37.0)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    corners = np.array([[-1, -0.25], [1, -0.25], [1, 0.25], [-1, 0.25]]) * [0.3, 1]
    inside = np.random.default_rng(1).uniform(-1, 1, (100, 2)) * [0.3, 0.25]
    xy = np.vstack([corners, inside]) @ R.T + [0.4, -0.2]
    centre, u, sides, area = pc.min_area_rectangle(xy)
    np.testing.assert_allclose(centre, [0.4, -0.2], atol=1e-12)
    assert sorted(sides) == pytest.approx([0.5, 0.6])
    assert area == pytest.approx(0.3)


def test_min_area_rectangle_degenerate():
    centre, u, sides, area = pc.min_area_rectangle(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))
    assert area == 0.0 and sides[0] == pytest.approx(np.sqrt(8))
    np.testing.assert_allclose(centre, [1, 1])
    assert pc.min_area_rectangle(np.array([[1.0, 2.0]]))[3] == 0.0


# ---------------------------------------------------------------------------- bounding box


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 100.0, -60.0, 179.0])
@pytest.mark.parametrize("xy", [(0.5, 0.2), (-0.4, -0.3)])
def test_fit_bounding_box_of_a_known_rotated_box(yaw_deg, xy):
    size = (0.16, 0.06, 0.21)
    oMo = pose((*xy, 0.105 + 0.02), yaw_deg)
    pts = pc.lattice_surface("box", size, oMo, step=0.004)
    box = pc.fit_bounding_box(pts)
    np.testing.assert_allclose(box.extents, size, atol=0.002)
    np.testing.assert_allclose(box.oMb[:3, 3], oMo[:3, 3], atol=0.002)
    assert_frame(box.oMb)
    # x along the box's own long side (x), up to sign; pointing away from the base
    assert abs(box.oMb[:3, 0] @ oMo[:3, 0]) == pytest.approx(1.0, abs=1e-6)
    assert box.oMb[:2, 0] @ np.asarray(xy) >= 0
    assert box.bottom == pytest.approx(0.02, abs=0.002)


def test_fit_bounding_box_x_along_the_longer_side_and_table():
    # the primitive's long side is its y axis: the fitted x must follow it
    oMo = pose((0.6, 0.0, 0.05), 10.0)
    pts = pc.lattice_surface("box", (0.04, 0.12, 0.1), oMo, step=0.004)
    box = pc.fit_bounding_box(pts, table_height=-0.1)
    np.testing.assert_allclose(box.extents, [0.12, 0.04, 0.2], atol=1e-9)
    assert abs(box.oMb[:3, 0] @ oMo[:3, 1]) == pytest.approx(1.0, abs=1e-9)
    assert box.oMb[0, 0] > 0  # away from the base at +x
    assert box.oMb[2, 3] == pytest.approx(-0.1 + 0.1)
    assert box.bottom == pytest.approx(-0.1)


def test_fit_bounding_box_ignores_the_table_when_given():
    oMo = pose((0.5, 0.1, 0.05), 25.0)
    obj = pc.lattice_surface("box", (0.1, 0.05, 0.1), oMo, step=0.004)
    g = np.linspace(0.3, 0.7, 40)
    X, Y = np.meshgrid(g, g - 0.1)
    table = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    box = pc.fit_bounding_box(np.vstack([obj, table]), table_height=0.0)
    np.testing.assert_allclose(box.extents, [0.1, 0.05, 0.1], atol=1e-9)


def test_fit_bounding_box_errors():
    with pytest.raises(CloudError):
        pc.fit_bounding_box(np.zeros((0, 3)))
    with pytest.raises(CloudError, match="above the table"):
        pc.fit_bounding_box(rng_points(), table_height=5.0)


# ------------------------------------------------------------------- lattice and scans


def test_lattice_surface_box_covers_the_faces():
    size = np.array([0.1, 0.05, 0.07])
    oMo = pose((0.3, 0.1, 0.2), rpy_deg=(10, 20, 30))
    pts = pc.lattice_surface("box", size, oMo, step=0.002)
    body = pc.transform_points(pts, np.linalg.inv(oMo))
    on_face = np.isclose(np.abs(body), size / 2, atol=1e-12)
    assert np.all(on_face.any(axis=1)) and np.all(np.abs(body) <= size / 2 + 1e-12)
    assert len(np.unique(body.round(9), axis=0)) == len(body)  # no duplicate edge points
    # expected count: 51 x 26 x 36 grid points per axis, surface only
    assert len(body) == 51 * 26 * 36 - 49 * 24 * 34


def test_lattice_surface_cylinder():
    r, h = 0.03, 0.1
    oMo = pose((0.5, 0.0, 0.05), 45.0)
    pts = pc.lattice_surface("cylinder", (r, h), oMo, step=0.002)
    body = pc.transform_points(pts, np.linalg.inv(oMo))
    rho = np.linalg.norm(body[:, :2], axis=1)
    on_side = np.isclose(rho, r, atol=1e-12)
    on_cap = np.isclose(np.abs(body[:, 2]), h / 2, atol=1e-12) & (rho < r)
    assert np.all(on_side | on_cap)
    assert on_side.sum() == int(np.ceil(2 * np.pi * r / 0.002)) * 51
    assert on_cap.sum() > 2 * 0.8 * np.pi * r**2 / 0.002**2


def test_lattice_surface_bad_size():
    with pytest.raises(CloudError, match="object.size"):
        pc.lattice_surface("box", (0.1, 0.1), np.eye(4))
    with pytest.raises(CloudError, match="object.shape"):
        pc.lattice_surface("sphere", (0.1,), np.eye(4))


SCAN = dict(
    shape="box",
    size=(0.16, 0.06, 0.21),
    oMo=pose((0.55, 0.0, 0.105), 20.0),
    camera=(0.9, 0.5, 0.6),
    resolution=(120, 90),
    noise=0.001,
)


def test_scan_is_deterministic_per_seed():
    a = pc.synthesize_scan(**SCAN, seed=3)
    b = pc.synthesize_scan(**SCAN, seed=3)
    c = pc.synthesize_scan(**SCAN, seed=4)
    assert len(a) > 300
    np.testing.assert_array_equal(a, b)
    assert a.shape == c.shape and not np.array_equal(a, c)


def test_scan_without_noise_lies_on_the_visible_faces():
    pts = pc.synthesize_scan(**{**SCAN, "noise": 0.0}, seed=0)
    oMo, half = SCAN["oMo"], np.asarray(SCAN["size"]) / 2
    body = pc.transform_points(pts, np.linalg.inv(oMo))
    assert np.all(np.abs(body) <= half + 1e-5)
    dist_to_face = np.min(np.abs(np.abs(body) - half), axis=1)
    assert dist_to_face.max() < 1e-5
    # the camera is on the +x, +y, +z side of the box: no point on the far faces or the bottom
    cam_body = pc.transform_points(np.array([SCAN["camera"]]), np.linalg.inv(oMo))[0]
    for axis in range(3):
        far = -np.sign(cam_body[axis]) * half[axis]
        assert not np.any(np.isclose(body[:, axis], far, atol=1e-5))
    assert pts[:, 2].min() >= -1e-5  # nothing below the object: no table points


def test_scan_noise_is_along_the_rays():
    clean = pc.synthesize_scan(**{**SCAN, "noise": 0.0}, seed=0)
    noisy = pc.synthesize_scan(**{**SCAN, "noise": 0.002}, seed=0)
    d = noisy - clean
    rays = clean - np.asarray(SCAN["camera"])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    along = np.sum(d * rays, axis=1)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), np.abs(along), atol=1e-6)
    assert np.std(along) == pytest.approx(0.002, rel=0.15)


def test_scan_of_a_cylinder_and_a_miss():
    pts = pc.synthesize_scan(
        "cylinder", (0.03, 0.12), pose((0.5, 0, 0.06)), (0.9, 0.0, 0.4), (80, 60), 0.0, 0
    )
    rho = np.linalg.norm(pts[:, :2] - [0.5, 0.0], axis=1)
    top = np.isclose(pts[:, 2], 0.12, atol=1e-5)
    assert np.all(np.isclose(rho, 0.03, atol=2e-4) | top) and top.any()
    assert np.all(pts[~top, 0] > 0.5 - 1e-4)  # the visible half faces the camera at +x
    # a camera looking straight down sees the top cap only
    down = pc.synthesize_scan(
        "cylinder", (0.03, 0.12), pose((0.5, 0, 0.06)), (0.5, 0, 0.6), (40, 30), 0.0, 0
    )
    assert len(down) > 10
    np.testing.assert_allclose(down[:, 2], 0.12, atol=1e-5)
    with pytest.raises(CloudError, match="object.scan.camera"):
        pc.synthesize_scan(
            "box", (0.1, 0.1, 0.1), pose((0.5, 0, 0.1)), (0.5, 0, 0.1), (20, 15), 0.0, 0
        )


# ------------------------------------------------------------------------------ outliers


def test_remove_outliers_drops_strays_keeps_surface():
    rng = np.random.default_rng(0)
    surface = pc.lattice_surface("box", (0.1, 0.1, 0.1), pose((0.5, 0, 0.05)), step=0.004)
    strays = rng.uniform([0.3, -0.2, 0.0], [0.7, 0.2, 0.3], (40, 3))
    near = np.column_stack(
        [rng.uniform(0.46, 0.54, 10), rng.uniform(-0.04, 0.04, 10), np.full(10, 0.13)]
    )
    cloud = np.vstack([surface, strays, near])  # near: 3 cm above the top face
    kept = pc.remove_outliers(cloud)
    kept_set = {tuple(p) for p in kept}
    far = [p for p in strays if np.min(np.linalg.norm(surface - p, axis=1)) > 0.02]
    assert len(far) > 20
    assert not any(tuple(p) in kept_set for p in far)
    assert not any(tuple(p) in kept_set for p in near)
    one_pass = {tuple(p) for p in pc.remove_outliers(cloud, passes=1)}
    assert len(one_pass) > len(kept)
    assert len(kept) > 0.9 * len(surface)
    # order is preserved
    idx = [np.flatnonzero(np.all(cloud == p, axis=1))[0] for p in kept[:50]]
    assert idx == sorted(idx)


def test_remove_outliers_small_cloud_untouched():
    pts = rng_points(10)
    np.testing.assert_array_equal(pc.remove_outliers(pts), pts)


# ------------------------------------------------------------------------------ the object


def test_build_object_box_lattice_keeps_its_frame():
    spec = ObjectSpec(
        shape="box",
        mass=0.4,
        size=(0.16, 0.06, 0.21),
        pose=PoseSpec((0.55, 0.0, 0.105), (0, 0, 0.4)),
    )
    model = pc.build_object(spec, None)
    np.testing.assert_array_equal(model.box.oMb, spec.pose.matrix())
    np.testing.assert_array_equal(model.box.extents, [0.16, 0.06, 0.21])
    assert model.table_height == pytest.approx(0.0, abs=1e-12)
    assert model.source == "lattice:box"
    body = model.points_body
    assert np.abs(body).max(axis=0) == pytest.approx(np.array([0.08, 0.03, 0.105]))
    assert pc.build_object(spec, -0.01).table_height == -0.01


def test_build_object_cylinder_lattice_extents():
    spec = ObjectSpec(
        shape="cylinder", mass=0.2, size=(0.03, 0.12), pose=PoseSpec((0.5, 0.1, 0.06))
    )
    model = pc.build_object(spec, None)
    np.testing.assert_array_equal(model.box.extents, [0.06, 0.06, 0.12])
    assert model.table_height == pytest.approx(0.0)


def test_build_object_scan_is_fitted_like_a_cloud():
    spec = ObjectSpec(
        shape="box",
        mass=0.4,
        size=(0.16, 0.06, 0.21),
        scan=ScanSpec(camera=(0.9, 0.5, 0.6), resolution=(160, 120), noise=0.001, seed=0),
        pose=PoseSpec((0.55, 0.0, 0.105), (0, 0, np.radians(20))),
    )
    model = pc.build_object(spec, 0.0)
    assert model.source == "scan:box"
    assert model.n_raw >= len(model.points_world) >= pc.MIN_POINTS
    np.testing.assert_allclose(model.box.extents, [0.16, 0.06, 0.21], atol=0.006)
    assert_frame(model.box.oMb)
    assert yaw_of(model.box.oMb) == pytest.approx(20.0, abs=2.0)
    assert model.table_height == 0.0 and model.box.bottom == pytest.approx(0.0)
    # without a table height: the bottom of the fitted box
    free = pc.build_object(spec, None)
    assert free.table_height == pytest.approx(free.box.bottom) and abs(free.table_height) < 0.01


def test_build_object_too_few_points():
    spec = ObjectSpec(
        shape="box",
        mass=0.1,
        size=(0.05, 0.05, 0.05),
        scan=ScanSpec(camera=(3.0, 0.0, 1.0), resolution=(16, 12), noise=0.0),
        pose=PoseSpec((0.5, 0.0, 0.025)),
    )
    with pytest.raises(CloudError, match="at least 50 points") as info:
        pc.build_object(spec, None, key_path="objects[0]")
    assert info.value.key_path == "objects[0].scan"


def test_build_object_cloud_errors(tmp_path):
    with pytest.raises(CloudError) as info:
        pc.build_object(ObjectSpec(shape="cloud", mass=0.1, cloud=tmp_path / "none.ply"), None)
    assert info.value.key_path == "object.cloud"
    np.save(tmp_path / "few.npy", rng_points(30))
    with pytest.raises(CloudError, match="at least 50 finite points"):
        pc.build_object(ObjectSpec(shape="cloud", mass=0.1, cloud=tmp_path / "few.npy"), None)


# ------------------------------------------------------------------------ real and shipped


PUBLISHED = {
    "cheezit_cracker_box.ply": (0.158, 0.060, 0.210),
    "domino_sugar_box.ply": (0.089, 0.038, 0.175),
}


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_real_scans(clouds_dir, name):
    spec = ObjectSpec(shape="cloud", mass=0.4, cloud=clouds_dir / name)
    model = pc.build_object(spec, None)
    long_, thin, height = model.box.extents
    p_long, p_thin, p_height = PUBLISHED[name]
    assert thin < 0.08  # the Panda can grip it across the thin side
    # a partial scan may miss the back face (smaller), smeared edges make it a bit larger
    assert thin <= p_thin + 0.012
    assert long_ == pytest.approx(p_long, abs=0.025)
    assert height == pytest.approx(p_height, abs=0.012)
    # outliers removed, not the object
    assert 0.85 * model.n_raw < len(model.points_world) < model.n_raw
    assert_frame(model.box.oMb)
    assert model.box.oMb[:2, 0] @ model.box.oMb[:2, 3] >= 0
    body = model.points_body
    half = model.box.extents / 2
    assert np.all(np.abs(body[:, :2]) <= half[:2] + 1e-9)
    assert np.all(body[:, 2] <= half[2] + 1e-9)
    # the bottom is a robust low quantile: a few points lie a little below it
    below = body[:, 2] < -half[2]
    assert below.mean() <= pc.BOTTOM_QUANTILE + 1e-3
    assert body[:, 2].min() > -half[2] - 0.003


def test_shipped_ritz_scan():
    assert RITZ.stat().st_size < 300_000
    with RITZ.open("rb") as fh:
        assert b"binary_little_endian" in fh.read(60)
    model = pc.build_object(ObjectSpec(shape="cloud", mass=0.2, cloud=RITZ), 0.0)
    np.testing.assert_allclose(model.box.extents, [0.19, 0.05, 0.14], atol=0.006)
    np.testing.assert_allclose(model.box.oMb[:3, 3], [0.52, -0.05, 0.07], atol=0.006)
    assert yaw_of(model.box.oMb) == pytest.approx(20.0, abs=1.5)
    assert model.n_raw - len(model.points_world) >= 0.02 * model.n_raw * 0.9


def _make_scan_module():
    spec = importlib.util.spec_from_file_location("make_scan", REPO / "tools" / "make_scan.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_make_scan_reproduces_the_shipped_file(tmp_path):
    # Ray casting (open3d/Embree) may differ in the last bits from one CPU to
    # another, so the points are compared, not the bytes: same header, same
    # count, same order, each point within 1 micrometre.
    out = tmp_path / "ritz.ply"
    assert _make_scan_module().main(["--out", str(out)]) == 0
    made, shipped = out.read_bytes(), RITZ.read_bytes()
    end = b"end_header\n"
    assert made[: made.index(end)] == shipped[: shipped.index(end)]
    a = pc.load_cloud(out)
    b = pc.load_cloud(RITZ)
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


@pytest.mark.parametrize("shape", ["disc", "square", "gauss", "grid"])
def test_convex_hull_2d_interior_filter_changes_nothing(shape):
    from regrasp_exec.perception.bounding_box import _monotone_chain

    rng = np.random.default_rng(5)
    if shape == "disc":
        r, t = np.sqrt(rng.uniform(0, 1, 5000)), rng.uniform(0, 2 * np.pi, 5000)
        xy = np.column_stack([r * np.cos(t), r * np.sin(t)])
    elif shape == "square":
        xy = rng.uniform(0, 1, (5000, 2))
    elif shape == "gauss":
        xy = rng.normal(0, 1, (5000, 2))
    else:  # collinear points on the boundary of a grid
        xy = np.stack(np.meshgrid(np.arange(30.0), np.arange(20.0)), axis=-1).reshape(-1, 2)
    np.testing.assert_array_equal(pc.convex_hull_2d(xy), _monotone_chain(np.unique(xy, axis=0)))
