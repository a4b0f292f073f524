"""Tests of regrasp_exec.plan.parse: shipped files load, defaults, units, and bad input.

``BAD_PLANS`` (and ``BAD_FILES``) are module-level so that the CLI tests can run
``regrasp check`` on the same malformed plans: ``from tests.plan.test_plan import BAD_PLANS``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_exec.exceptions import InputError, PlanError, RobotFileError
from regrasp_exec.plan import parse as plan_mod
from regrasp_exec.plan.parse import CLOUD_EXTENSIONS, Plan, load_plan, load_robot_spec, parse_plan

REPO = Path(__file__).resolve().parents[2]
SHIPPED_PLANS = sorted((REPO / "plans").glob("*.yaml"))
REAL_SCAN_PLANS = sorted((REPO / "tests" / "plans").glob("*.yaml"))
ROBOT_FILES = sorted((REPO / "robots").glob("*.yaml"))

# A valid plan, split in parts that the malformed cases below replace one at a time.
_OBJ = "object: {shape: box, size: [0.16, 0.06, 0.21], mass: 0.4, pose: {xyz: [0.5, 0.0, 0.105]}}\n"
_MOT = "motions:\n  - pivot: {edge: +x}\n"
VALID_PLAN = "robot: panda\n" + _OBJ + _MOT


def _obj(**kw: str) -> str:
    """The object line with some keys replaced (values are YAML text; None drops the key)."""
    keys = {
        "shape": "box",
        "size": "[0.16, 0.06, 0.21]",
        "mass": "0.4",
        "pose": "{xyz: [0.5, 0.0, 0.105]}",
    }
    keys.update(kw)
    return "object: {" + ", ".join(f"{k}: {v}" for k, v in keys.items() if v is not None) + "}\n"


def _cloud(**kw: str) -> str:
    keys = {"shape": "cloud", "cloud": "scan.ply", "mass": "0.4"}
    keys.update(kw)
    return "object: {" + ", ".join(f"{k}: {v}" for k, v in keys.items() if v is not None) + "}\n"


def _motions(*lines: str) -> str:
    return "motions:\n" + "".join(f"  - {m}\n" for m in lines)


_SCAN = "scan: {camera: [0.9, 0.5, 0.6], resolution: [160, 120]}"

# fmt: off
#: (id, plan YAML text, expected key path of the PlanError). Each is written to
#: ``tmp_path/plan.yaml`` (no other file beside it) and must fail to load.
BAD_PLANS: list[tuple[str, str, str]] = [
    # unknown keys anywhere (typos are never ignored)
    ("unknown_top_key", VALID_PLAN + "thresholds: {eta: 0.7}\ngird: 0.01\n", "gird"),
    ("typo_object_key", _obj(sise="[0.1, 0.1, 0.1]") + _MOT, "object.sise"),
    ("unknown_motion_param", _OBJ + _motions("pivot: {edge: +x, angle: 90}"), "motions[0].pivot.angle"),
    ("unknown_motion_kind", _OBJ + _motions("pickup: {height: 0.1}", "pivto: {edge: +x}"), "motions[1].pivto"),
    ("unknown_env_key", VALID_PLAN + "environment: {frictoin: {table: 0.3}}\n", "environment.frictoin"),
    ("unknown_friction_key", VALID_PLAN + "environment: {friction: {tabel: 0.3}}\n", "environment.friction.tabel"),
    ("unknown_threshold_key", VALID_PLAN + "thresholds: {etta: 0.7}\n", "thresholds.etta"),
    ("unknown_pose_key", _obj(pose="{xyz: [0.5, 0, 0.1], quat: [1, 0, 0, 0]}") + _MOT, "object.pose.quat"),
    ("unknown_scan_key", _obj(scan="{camera: [0.9, 0.5, 0.6], resolutoin: [16, 12]}") + _MOT, "object.scan.resolutoin"),
    ("rpy_in_radians_key", _obj(pose="{xyz: [0.5, 0, 0.1], rpy: [0, 0, 1.57]}") + _MOT, "object.pose.rpy"),
    # missing required keys
    ("missing_object", "robot: panda\n" + _MOT, "object"),
    ("missing_motions", _OBJ, "motions"),
    ("missing_shape", _obj(shape=None) + _MOT, "object.shape"),
    ("missing_mass", _obj(mass=None) + _MOT, "object.mass"),
    ("missing_box_size", _obj(size=None) + _MOT, "object.size"),
    ("missing_box_pose", _obj(pose=None) + _MOT, "object.pose"),
    ("missing_pose_xyz", _obj(pose="{rpy_deg: [0, 0, 0]}") + _MOT, "object.pose.xyz"),
    # wrong types, NaN/inf, signs
    ("shape_unknown", _obj(shape="sphere") + _MOT, "object.shape"),
    ("mass_bool", _obj(mass="true") + _MOT, "object.mass"),
    ("mass_zero", _obj(mass="0") + _MOT, "object.mass"),
    ("mass_negative", _obj(mass="-0.4") + _MOT, "object.mass"),
    ("mass_text", _obj(mass="heavy") + _MOT, "object.mass"),
    ("mass_yaml11_exponent", _obj(mass="4e-1") + _MOT, "object.mass"),
    ("size_negative", _obj(size="[0.16, -0.06, 0.21]") + _MOT, "object.size[1]"),
    ("size_nan", _obj(size="[.nan, 0.06, 0.21]") + _MOT, "object.size[0]"),
    ("size_two_values_for_box", _obj(size="[0.16, 0.06]") + _MOT, "object.size"),
    ("size_scalar", _obj(size="0.1") + _MOT, "object.size"),
    ("cylinder_size_three", _obj(shape="cylinder", size="[0.03, 0.03, 0.2]") + _MOT, "object.size"),
    ("cylinder_radius_zero", _obj(shape="cylinder", size="[0.0, 0.2]") + _MOT, "object.size[0]"),
    ("pose_xyz_inf", _obj(pose="{xyz: [0.5, 0.0, .inf]}") + _MOT, "object.pose.xyz[2]"),
    ("pose_rpy_two_values", _obj(pose="{xyz: [0.5, 0, 0.1], rpy_deg: [0, 0]}") + _MOT, "object.pose.rpy_deg"),
    ("pose_not_mapping", _obj(pose="[0.5, 0.0, 0.105]") + _MOT, "object.pose"),
    ("grid_zero", VALID_PLAN + "grid: 0\n", "grid"),
    ("grid_negative", VALID_PLAN + "grid: -0.01\n", "grid"),
    ("grid_text", VALID_PLAN + "grid: fine\n", "grid"),
    ("eta_above_one", VALID_PLAN + "thresholds: {eta: 1.5}\n", "thresholds.eta"),
    ("gamma_negative", VALID_PLAN + "thresholds: {gamma: -0.1}\n", "thresholds.gamma"),
    ("friction_table_nan", VALID_PLAN + "environment: {friction: {table: .nan}}\n", "environment.friction.table"),
    ("friction_table_negative", VALID_PLAN + "environment: {friction: {table: -0.3}}\n", "environment.friction.table"),
    ("friction_gripper_bool", VALID_PLAN + "environment: {friction: {gripper: yes}}\n", "environment.friction.gripper"),
    ("friction_gripper_zero", VALID_PLAN + "environment: {friction: {gripper: 0.0}}\n", "environment.friction.gripper"),
    ("table_height_text", VALID_PLAN + "environment: {table_height: floor}\n", "environment.table_height"),
    ("name_not_text", VALID_PLAN + "name: 42\n", "name"),
    ("robot_base_xyz_short", VALID_PLAN + "robot_base: {xyz: [0, 0]}\n", "robot_base.xyz"),
    # robot lookup
    ("robot_unknown", _OBJ.replace("object", "robot: pandda\nobject", 1) + _MOT, "robot"),
    ("robot_path", _OBJ.replace("object", "robot: ../robots/panda\nobject", 1) + _MOT, "robot"),
    ("robot_not_text", _OBJ.replace("object", "robot: [panda]\nobject", 1) + _MOT, "robot"),
    # motions list and entries
    ("motions_empty", _OBJ + "motions: []\n", "motions"),
    ("motions_mapping", _OBJ + "motions: {pivot: {edge: +x}}\n", "motions"),
    ("motion_two_keys", _OBJ + "motions:\n  - pivot: {edge: +x}\n    pickup: {height: 0.1}\n", "motions[0]"),
    ("motion_bare_string", _OBJ + _motions("pivot: {edge: +x}", "pickup"), "motions[1]"),
    ("motion_number", _OBJ + _motions("3"), "motions[0]"),
    ("motion_params_list", _OBJ + _motions("pickup: [0.1]"), "motions[0].pickup"),
    # pivot
    ("pivot_edge_without_sign", _OBJ + _motions("pivot: {edge: x}"), "motions[0].pivot.edge"),
    ("pivot_edge_z", _OBJ + _motions("pivot: {edge: +z}"), "motions[0].pivot.edge"),
    ("pivot_edge_missing", _OBJ + _motions("pivot: {angle_deg: 90}"), "motions[0].pivot.edge"),
    ("pivot_no_params", _OBJ + _motions("pivot:"), "motions[0].pivot.edge"),
    ("pivot_angle_negative", _OBJ + _motions("pivot: {edge: +x, angle_deg: -30}"), "motions[0].pivot.angle_deg"),
    ("pivot_angle_over_90", _OBJ + _motions("pivot: {edge: +x, angle_deg: 120}"), "motions[0].pivot.angle_deg"),
    # slide / translate / pickup
    ("slide_z_component", _OBJ + _motions("slide: {direction: [1, 0, 0.2], distance: 0.1}"), "motions[0].slide.direction[2]"),
    ("slide_zero_direction", _OBJ + _motions("slide: {direction: [0, 0, 0], distance: 0.1}"), "motions[0].slide.direction"),
    ("slide_direction_two_values", _OBJ + _motions("slide: {direction: [1, 0], distance: 0.1}"), "motions[0].slide.direction"),
    ("slide_distance_zero", _OBJ + _motions("slide: {direction: [1, 0, 0], distance: 0}"), "motions[0].slide.distance"),
    ("slide_distance_missing", _OBJ + _motions("slide: {direction: [1, 0, 0]}"), "motions[0].slide.distance"),
    ("translate_distance_inf", _OBJ + _motions("translate: {direction: [0, 0, 1], distance: .inf}"), "motions[0].translate.distance"),
    ("translate_direction_bool", _OBJ + _motions("translate: {direction: [0, 0, true], distance: 0.1}"), "motions[0].translate.direction[2]"),
    ("pickup_height_missing", _OBJ + _motions("pickup: {}"), "motions[0].pickup.height"),
    ("pickup_height_negative", _OBJ + _motions("pickup: {height: -0.1}"), "motions[0].pickup.height"),
    # screw / pose
    ("screw_axis_zero", _OBJ + _motions("pickup: {height: 0.1}", "screw: {axis: [0, 0, 0], point: [0.5, 0, 0.3], angle_deg: 90}"), "motions[1].screw.axis"),
    ("screw_angle_zero", _OBJ + _motions("screw: {axis: [1, 0, 0], point: [0.5, 0, 0.3], angle_deg: 0}"), "motions[0].screw.angle_deg"),
    ("screw_point_missing", _OBJ + _motions("screw: {axis: [1, 0, 0], angle_deg: 90}"), "motions[0].screw.point"),
    ("screw_pitch_nan", _OBJ + _motions("screw: {axis: [1, 0, 0], point: [0.5, 0, 0.3], angle_deg: 90, pitch: .nan}"), "motions[0].screw.pitch"),
    ("pose_motion_missing_xyz", _OBJ + _motions("pose: {rpy_deg: [0, 0, 90]}"), "motions[0].pose.xyz"),
    ("pose_motion_bad_rpy", _OBJ + _motions("pose: {xyz: [0.5, 0, 0.2], rpy_deg: [0, 0, ninety]}"), "motions[0].pose.rpy_deg[2]"),
    # clouds and scans
    ("cloud_without_file", _cloud(cloud=None) + _MOT, "object.cloud"),
    ("cloud_missing_file", _cloud(cloud="data/missing.ply") + _MOT, "object.cloud"),
    ("cloud_bad_extension", _cloud(cloud="scan.obj") + _MOT, "object.cloud"),
    ("cloud_path_not_text", _cloud(cloud="[scan.ply]") + _MOT, "object.cloud"),
    ("scan_on_cloud", _cloud(**{"scan": "{camera: [0.9, 0.5, 0.6]}"}) + _MOT, "object.scan"),
    ("size_on_cloud", _cloud(size="[0.1, 0.05, 0.2]") + _MOT, "object.size"),
    ("pose_on_cloud", _cloud(pose="{xyz: [0.5, 0, 0.1]}") + _MOT, "object.pose"),
    ("cloud_on_box", _obj(cloud="scan.ply") + _MOT, "object.cloud"),
    ("scan_camera_missing", _obj(scan="{resolution: [160, 120]}") + _MOT, "object.scan.camera"),
    ("scan_resolution_float", _obj(scan="{camera: [0.9, 0.5, 0.6], resolution: [160, 120.5]}") + _MOT, "object.scan.resolution[1]"),
    ("scan_resolution_zero", _obj(scan="{camera: [0.9, 0.5, 0.6], resolution: [0, 120]}") + _MOT, "object.scan.resolution[0]"),
    ("scan_resolution_one_value", _obj(scan="{camera: [0.9, 0.5, 0.6], resolution: [160]}") + _MOT, "object.scan.resolution"),
    ("scan_noise_negative", _obj(scan="{camera: [0.9, 0.5, 0.6], noise: -0.001}") + _MOT, "object.scan.noise"),
    ("scan_seed_bool", _obj(scan="{camera: [0.9, 0.5, 0.6], seed: false}") + _MOT, "object.scan.seed"),
    ("object_not_mapping", "object: box\n" + _MOT, "object"),
    # obstacles (environment.obstacles)
    ("obstacles_not_a_list", VALID_PLAN + "environment: {obstacles: {box: {}}}\n", "environment.obstacles"),
    ("obstacle_unknown_kind", VALID_PLAN + "environment: {obstacles: [{sphere: {radius: 0.1}}]}\n", "environment.obstacles[0].sphere"),
    ("obstacle_two_kinds", VALID_PLAN + "environment: {obstacles: [{box: {}, cylinder: {}}]}\n", "environment.obstacles[0]"),
    ("obstacle_unknown_key", VALID_PLAN + "environment: {obstacles: [{box: {size: [0.1, 0.1, 0.1], pose: {xyz: [0.8, 0, 0.05]}, colour: red}}]}\n", "environment.obstacles[0].box.colour"),
    ("obstacle_box_size_two", VALID_PLAN + "environment: {obstacles: [{box: {size: [0.1, 0.1], pose: {xyz: [0.8, 0, 0.05]}}}]}\n", "environment.obstacles[0].box.size"),
    ("obstacle_box_size_negative", VALID_PLAN + "environment: {obstacles: [{box: {size: [0.1, -0.1, 0.1], pose: {xyz: [0.8, 0, 0.05]}}}]}\n", "environment.obstacles[0].box.size[1]"),
    ("obstacle_pose_missing", VALID_PLAN + "environment: {obstacles: [{box: {size: [0.1, 0.1, 0.1]}}]}\n", "environment.obstacles[0].box.pose"),
    ("obstacle_pose_xyz_missing", VALID_PLAN + "environment: {obstacles: [{box: {size: [0.1, 0.1, 0.1], pose: {rpy_deg: [0, 0, 10]}}}]}\n", "environment.obstacles[0].box.pose.xyz"),
    ("obstacle_cylinder_radius_missing", VALID_PLAN + "environment: {obstacles: [{cylinder: {height: 0.2, pose: {xyz: [0.8, 0, 0.1]}}}]}\n", "environment.obstacles[0].cylinder.radius"),
    ("obstacle_cylinder_height_bool", VALID_PLAN + "environment: {obstacles: [{cylinder: {radius: 0.03, height: true, pose: {xyz: [0.8, 0, 0.1]}}}]}\n", "environment.obstacles[0].cylinder.height"),
    ("obstacle_mesh_missing_file", VALID_PLAN + "environment: {obstacles: [{mesh: {path: data/bin.stl, pose: {xyz: [0.8, 0, 0]}}}]}\n", "environment.obstacles[0].mesh.path"),
    ("obstacle_mesh_extension", VALID_PLAN + "environment: {obstacles: [{mesh: {path: bin.step, pose: {xyz: [0.8, 0, 0]}}}]}\n", "environment.obstacles[0].mesh.path"),
    ("obstacle_mesh_scale_zero", VALID_PLAN + "environment: {obstacles: [{mesh: {path: bin.stl, scale: 0, pose: {xyz: [0.8, 0, 0]}}}]}\n", "environment.obstacles[0].mesh.scale"),
]
# fmt: on

#: (id, file text, a fragment of the message): errors about the file as a whole
#: (key path ""), plus the top level not being a plan mapping.
BAD_FILES: list[tuple[str, str, str]] = [
    ("invalid_yaml", "object: {shape: box\nmotions: [\n", "valid YAML"),
    ("tab_indent", "object:\n\tshape: box\n", "valid YAML"),
    ("top_level_list", "- pivot: {edge: +x}\n", "a mapping"),
    ("top_level_scalar", "just text\n", "a mapping"),
    ("empty_file", "", "empty"),
    ("comments_only", "# nothing here\n", "empty"),
    ("duplicate_key", _OBJ + _MOT + "motions: []\n", "duplicate key 'motions'"),
]


def _write(tmp_path: Path, text: str, name: str = "plan.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ----------------------------------------------------------------------------- shipped files


def test_shipped_file_lists_are_complete():
    names = {p.name for p in SHIPPED_PLANS}
    for skeleton in ("pivot3", "slide_pivot_slide", "slide_pivot_pickup"):
        assert f"cheezit_{skeleton}.yaml" in names
        assert f"domino_{skeleton}.yaml" in names
        assert f"real_cheezit_{skeleton}.yaml" in {p.name for p in REAL_SCAN_PLANS}
        assert f"real_domino_{skeleton}.yaml" in {p.name for p in REAL_SCAN_PLANS}
    assert {"pringles_pour.yaml", "spam_pour.yaml", "ritz_cloud_pivot3.yaml"} <= names
    assert len(REAL_SCAN_PLANS) == 6
    assert ROBOT_FILES


@pytest.mark.parametrize("path", SHIPPED_PLANS, ids=lambda p: p.name)
def test_shipped_plan_loads(path):
    plan = load_plan(path)
    assert isinstance(plan, Plan)
    assert plan.path == path.resolve()
    assert plan.robot.name == ("fr3" if path.stem.endswith("_fr3") else "panda")
    assert len(plan.motions) >= 2
    if plan.object.shape == "cloud":
        src = plan.object.cloud or plan.object.depth_image.path  # a cloud file or a depth image
        assert src.is_file()
        assert src.is_relative_to(REPO / "plans")  # shipped: inside the repository
    else:
        # on the table (z = 0), upright, within the Panda's comfortable reach
        pose = plan.object.pose
        height = plan.object.size[-1]
        assert pose.rpy[:2] == (0.0, 0.0)
        assert pose.xyz[2] == pytest.approx(height / 2)
        assert 0.45 <= pose.xyz[0] <= 0.6 and abs(pose.xyz[1]) <= 0.15
        assert plan.environment.table_height == 0.0


def test_shipped_plans_cover_every_motion_kind_and_a_scan():
    plans = [load_plan(p) for p in SHIPPED_PLANS]
    kinds = {m.kind for p in plans for m in p.motions}
    assert {"pivot", "slide", "pickup", "screw"} <= kinds
    assert any(p.object.scan is not None for p in plans)
    assert any(p.object.shape == "cylinder" for p in plans)
    ritz = load_plan(REPO / "plans" / "ritz_cloud_pivot3.yaml")
    assert ritz.object.cloud == (REPO / "plans" / "data" / "ritz_scan.ply").resolve()


def test_cheezit_pivot3_is_the_papers_example():
    plan = load_plan(REPO / "plans" / "cheezit_pivot3.yaml")
    assert plan.object.size == (0.158, 0.06, 0.21)
    assert plan.object.mass == 0.411
    assert [m.kind for m in plan.motions] == ["pivot"] * 3
    e1, e2, e3 = (m.edge for m in plan.motions)
    assert e1 == e2 and e3[1] != e1[1]  # the third pivot is about a perpendicular edge


@pytest.mark.parametrize("path", REAL_SCAN_PLANS, ids=lambda p: p.name)
def test_real_scan_plan_loads(path, clouds_dir):
    plan = load_plan(path)
    assert plan.object.shape == "cloud"
    assert plan.object.cloud.parent == clouds_dir.resolve()
    assert plan.object.cloud.name in {"cheezit_cracker_box.ply", "domino_sugar_box.ply"}
    mass = {"cheezit_cracker_box.ply": 0.411, "domino_sugar_box.ply": 0.514}[plan.object.cloud.name]
    assert plan.object.mass == mass
    assert plan.object.pose is None and plan.object.size is None


@pytest.mark.parametrize("path", ROBOT_FILES, ids=lambda p: p.name)
def test_robot_file_loads(path):
    spec = load_robot_spec(path)
    n = len(spec.arm_joints)
    assert n == 7 and len(spec.finger_joints) == 2
    for v in (spec.q_min, spec.q_max, spec.v_max, spec.a_max, spec.j_max, spec.q_home):
        assert len(v) == n
    assert all(lo < q < hi for lo, q, hi in zip(spec.q_min, spec.q_home, spec.q_max, strict=True))
    raw = yaml.safe_load(path.read_text())
    for key, value in raw.get("gripper", {}).items():  # from the file, not the dataclass defaults
        assert getattr(spec.gripper, key) == value
    assert spec.q_max == tuple(raw["limits"]["q_max"])


# ----------------------------------------------------------------------------- defaults and units


def test_defaults(tmp_path):
    text = _obj(scan="{camera: [0.9, 0.5, 0.6]}") + _motions(
        "pivot: {edge: -y}", "screw: {axis: [1, 0, 0], point: [0.5, 0, 0.3], angle_deg: 30}"
    )
    plan = load_plan(_write(tmp_path, text, "my_plan.yaml"))
    assert plan.name == "my_plan"
    assert plan.robot.name == "panda"
    assert plan.robot_base == plan.robot.base
    assert (plan.thresholds.eta, plan.thresholds.gamma) == (0.75, 0.25)
    assert (plan.environment.friction.gripper, plan.environment.friction.table) == (0.4, 0.3)
    assert plan.environment.table_height is None
    assert plan.grid == 0.01
    assert plan.motions[0].angle == pytest.approx(math.pi / 2)
    assert plan.motions[1].pitch == 0.0
    assert plan.object.pose.rpy == (0.0, 0.0, 0.0)
    scan = plan.object.scan
    assert (scan.resolution, scan.noise, scan.seed) == ((160, 120), 0.001, 0)
    assert isinstance(scan.resolution[0], int)


def test_robot_base_defaults_to_the_robot_files(tmp_path, monkeypatch):
    robots = tmp_path / "robots"
    robots.mkdir()
    data = yaml.safe_load((REPO / "robots" / "panda.yaml").read_text())
    data["base"] = {"xyz": [0.1, -0.2, 0.05], "rpy_deg": [0, 0, 90]}
    (robots / "moved.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.setattr(plan_mod, "ROBOTS_DIR", robots)
    plan = load_plan(_write(tmp_path, "robot: moved\n" + _OBJ + _MOT))
    assert plan.robot_base.xyz == (0.1, -0.2, 0.05)
    assert plan.robot_base.rpy == pytest.approx((0.0, 0.0, math.pi / 2))
    # and the plan's own robot_base wins
    plan = load_plan(
        _write(tmp_path, "robot: moved\nrobot_base: {xyz: [0, 0, 0.3]}\n" + _OBJ + _MOT)
    )
    assert plan.robot_base.xyz == (0.0, 0.0, 0.3) and plan.robot_base.rpy == (0.0, 0.0, 0.0)
    with pytest.raises(PlanError, match="one of moved"):
        load_plan(_write(tmp_path, "robot: panda\n" + _OBJ + _MOT))


def test_degrees_become_radians(tmp_path):
    text = (
        "robot_base: {xyz: [0, 0, 0], rpy_deg: [0, 0, -90]}\n"
        + _obj(pose="{xyz: [0.5, 0, 0.105], rpy_deg: [180, 45, 90]}")
        + _motions(
            "pivot: {edge: +y, angle_deg: 45}",
            "screw: {axis: [0, 1, 0], point: [0.5, 0, 0.3], angle_deg: -120, pitch: 0.01}",
            "pose: {xyz: [0.5, 0.1, 0.2], rpy_deg: [0, 90, 0]}",
        )
    )
    plan = load_plan(_write(tmp_path, text))
    assert plan.robot_base.rpy == pytest.approx((0, 0, -math.pi / 2))
    assert plan.object.pose.rpy == pytest.approx((math.pi, math.pi / 4, math.pi / 2))
    assert plan.motions[0].angle == pytest.approx(math.pi / 4)
    assert plan.motions[1].angle == pytest.approx(-2 * math.pi / 3)
    assert plan.motions[1].pitch == 0.01
    assert plan.motions[2].pose.rpy == pytest.approx((0, math.pi / 2, 0))
    # the pose matrix follows R = Rz(yaw) Ry(pitch) Rx(roll)
    R = plan.object.pose.matrix()[:3, :3]
    assert R @ np.array([1.0, 0, 0]) == pytest.approx(
        [0, 1 / math.sqrt(2), -1 / math.sqrt(2)], abs=1e-12
    )


def test_directions_are_normalized(tmp_path):
    text = _OBJ + _motions(
        "slide: {direction: [3, 4, 0], distance: 0.1}",
        "translate: {direction: [0, 0, 2], distance: 0.05}",
        "screw: {axis: [1, 1, 0], point: [0.5, 0, 0.3], angle_deg: 90}",
    )
    slide, translate, screw = load_plan(_write(tmp_path, text)).motions
    assert slide.direction == pytest.approx((0.6, 0.8, 0.0))
    assert translate.direction == (0.0, 0.0, 1.0)
    assert screw.axis == pytest.approx((1 / math.sqrt(2), 1 / math.sqrt(2), 0.0))
    assert (slide.distance, translate.distance) == (0.1, 0.05)
    assert slide.key_path == "motions[0].slide" and screw.key_path == "motions[2].screw"
    assert screw.edge is None and slide.axis is None  # only the fields of the kind are set


def test_cloud_path_is_relative_to_the_plan_file(tmp_path, monkeypatch):
    sub = tmp_path / "plans" / "data"
    sub.mkdir(parents=True)
    np.save(sub / "c.npy", np.zeros((10, 3)))
    path = _write(tmp_path / "plans", _cloud(cloud="data/c.npy") + _MOT)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    plan = load_plan(Path("..") / "plans" / "plan.yaml")
    assert plan.object.cloud == (sub / "c.npy").resolve()
    assert plan.path == path.resolve()
    assert plan.object.cloud.suffix in CLOUD_EXTENSIONS


def test_plan_is_frozen(tmp_path):
    plan = load_plan(_write(tmp_path, VALID_PLAN))
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.grid = 0.02
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.motions[0].edge = "-x"


def test_parse_plan_accepts_python_values(tmp_path):
    data = {
        "object": {
            "shape": "cylinder",
            "size": (np.float64(0.0375), 0.25),
            "mass": np.float32(0.2),
            "pose": {"xyz": (0.5, 0, 0.125)},
        },
        "motions": [{"pickup": {"height": 0.1}}],
        "grid": np.float64(0.005),
    }
    plan = parse_plan(data, tmp_path / "inline.yaml")
    assert plan.name == "inline" and plan.grid == 0.005
    assert plan.object.size == (0.0375, 0.25)
    assert type(plan.object.mass) is float and type(plan.object.size[0]) is float


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("case_id, text, key_path", BAD_PLANS, ids=[c[0] for c in BAD_PLANS])
def test_malformed_plan(tmp_path, case_id, text, key_path):
    yaml.safe_load(text)  # each case is valid YAML: the error is about the content
    path = _write(tmp_path, text)
    with pytest.raises(PlanError) as info:
        load_plan(path)
    err = info.value
    msg = str(err)
    assert err.key_path == key_path, msg
    assert msg.startswith(f"{path}: {key_path}: "), msg
    assert "\n" not in msg
    assert err.expected and err.file == str(path)


@pytest.mark.parametrize("case_id, text, fragment", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_malformed_file(tmp_path, case_id, text, fragment):
    path = _write(tmp_path, text)
    with pytest.raises(PlanError) as info:
        load_plan(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert fragment in msg and "\n" not in msg
    assert info.value.key_path == ""


def test_missing_plan_file(tmp_path):
    with pytest.raises(PlanError, match="an existing plan file") as info:
        load_plan(tmp_path / "nope.yaml")
    assert str(tmp_path / "nope.yaml") in str(info.value)
    with pytest.raises(PlanError, match="not a folder"):
        load_plan(tmp_path)


def test_yaml_error_names_the_line(tmp_path):
    path = _write(tmp_path, "object: {shape: box}\nmotions:\n  - pivot: {edge: +x\n")
    with pytest.raises(PlanError, match=r"valid YAML \(line \d+, column \d+"):
        load_plan(path)


@pytest.mark.parametrize(
    "text, fragment",
    [
        (_obj(sise="[0.1, 0.1, 0.1]", size=None) + _MOT, "did you mean 'size'?"),
        (_OBJ + _motions("pivot: {edge: +x, angle: 90}"), "did you mean 'angle_deg'?"),
        (_OBJ + _motions("pickp: {height: 0.1}"), "did you mean 'pickup'?"),
        (_OBJ + _motions("pivot: {edge: x}"), "did you mean '+x' or '-x'?"),
        (_obj(shape="bx") + _MOT, "one of box, cylinder, cloud"),
        (_OBJ.replace("object", "robot: pnda\nobject", 1) + _MOT, "did you mean 'panda'?"),
        (_obj(mass="4e-1") + _MOT, "YAML reads 1e-3 as text"),
        (_obj(mass="true") + _MOT, "(got True)"),
        (
            _OBJ + _motions("pivot: {edge: +z}"),
            "one of +x, -x, +y, -y (the horizontal world direction toward which the box tips) (got '+z')",
        ),
        (_cloud(cloud="scan.obj") + _MOT, "one of .ply, .pcd, .xyz, .npy"),
        (_cloud(cloud="data/missing.ply") + _MOT, "an existing cloud file"),
        (_OBJ + _motions("slide: {direction: [1, 0, 0.2], distance: 0.1}"), "horizontal"),
        (_OBJ + _motions("slide: {direction: [0, 0, 0], distance: 0.1}"), "not the zero vector"),
    ],
)
def test_messages_say_what_is_expected(tmp_path, text, fragment):
    with pytest.raises(PlanError) as info:
        load_plan(_write(tmp_path, text))
    assert fragment in str(info.value)


def test_missing_cloud_message_gives_the_resolved_path(tmp_path):
    path = _write(tmp_path, _cloud(cloud="data/missing.ply") + _MOT)
    with pytest.raises(PlanError) as info:
        load_plan(path)
    assert str((tmp_path / "data" / "missing.ply").resolve()) in str(info.value)


def test_plan_errors_are_input_errors(tmp_path):
    with pytest.raises(InputError):
        load_plan(_write(tmp_path, "motions: []\n"))


# ----------------------------------------------------------------------------- robot files


def _robot_data() -> dict:
    return yaml.safe_load((REPO / "robots" / "panda.yaml").read_text())


def _drop(d: dict, key: str) -> dict:
    d.pop(key)
    return d


def _set(d: dict, path: str, value) -> dict:
    node = d
    *head, last = path.split(".")
    for k in head:
        node = node[k]
    node[last] = value
    return d


BAD_ROBOTS = [
    ("missing_urdf", lambda d: _drop(d, "urdf"), "urdf"),
    ("missing_limits", lambda d: _drop(d, "limits"), "limits"),
    ("missing_q_home", lambda d: _drop(d, "q_home"), "q_home"),
    ("unknown_key", lambda d: _set(d, "gripperr", {}), "gripperr"),
    ("unknown_limit", lambda d: _set(d, "limits.v_maxx", [1.0] * 7), "limits.v_maxx"),
    ("short_v_max", lambda d: _set(d, "limits.v_max", [1.0] * 6), "limits.v_max"),
    ("negative_a_max", lambda d: _set(d, "limits.a_max", [15.0] * 6 + [-1.0]), "limits.a_max[6]"),
    (
        "q_min_above_q_max",
        lambda d: _set(d, "limits.q_min", [0.0] * 3 + [0.0] + [0.0] * 3),
        "limits.q_max[3]",
    ),
    ("q_home_outside", lambda d: _set(d, "q_home", [0.0] * 7), "q_home[3]"),
    ("joint_names_not_list", lambda d: _set(d, "arm_joints", "panda_joint1"), "arm_joints"),
    ("gripper_negative", lambda d: _set(d, "gripper.max_opening", -0.08), "gripper.max_opening"),
    ("gripper_unknown", lambda d: _set(d, "gripper.opening", 0.08), "gripper.opening"),
    ("base_rpy_short", lambda d: _set(d, "base.rpy_deg", [0, 0]), "base.rpy_deg"),
    ("urdf_not_text", lambda d: _set(d, "urdf", 3), "urdf"),
    ("missing_links", lambda d: _drop(d, "links"), "links"),
    ("links_unknown", lambda d: _set(d, "links.palm", "panda_hand"), "links.palm"),
    ("one_finger", lambda d: _set(d, "links.fingers", ["panda_leftfinger"]), "links.fingers"),
    ("flange_not_text", lambda d: _set(d, "links.flange", 8), "links.flange"),
    ("files_unknown", lambda d: _set(d, "files", "here"), "files"),
]


@pytest.mark.parametrize("case_id, mutate, key_path", BAD_ROBOTS, ids=[c[0] for c in BAD_ROBOTS])
def test_malformed_robot_file(tmp_path, case_id, mutate, key_path):
    path = _write(tmp_path, yaml.safe_dump(mutate(_robot_data())), "robot.yaml")
    with pytest.raises(RobotFileError) as info:
        load_robot_spec(path)
    assert info.value.key_path == key_path, str(info.value)
    assert str(info.value).startswith(f"{path}: {key_path}: ")


def test_robot_file_not_found_or_not_yaml(tmp_path):
    with pytest.raises(RobotFileError, match="an existing robot file"):
        load_robot_spec(tmp_path / "none.yaml")
    with pytest.raises(RobotFileError, match="valid YAML"):
        load_robot_spec(_write(tmp_path, "limits: [\n", "r.yaml"))
    with pytest.raises(RobotFileError, match="mapping"):
        load_robot_spec(_write(tmp_path, "- a\n", "r.yaml"))


def test_bad_robot_file_named_by_a_plan_is_reported(tmp_path, monkeypatch):
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "broken.yaml").write_text(yaml.safe_dump(_drop(_robot_data(), "srdf")))
    monkeypatch.setattr(plan_mod, "ROBOTS_DIR", robots)
    with pytest.raises(RobotFileError) as info:
        load_plan(_write(tmp_path, "robot: broken\n" + _OBJ + _MOT))
    assert info.value.key_path == "srdf"
    assert "broken.yaml" in str(info.value)


# ----------------------------------------------------------------------------- the fingers' profile


@given(w0=st.floats(0.0, 0.08), w1=st.floats(0.0, 0.08))
@settings(max_examples=60, deadline=None)
def test_the_fingers_move_within_their_speed_and_acceleration(w0, w1):
    """The opening goes from w0 to w1 monotonically, in motion_time, its rate at most the
    gripper's speed and its change of rate at most its acceleration (1 ms differences)."""
    from regrasp_exec.plan.plan_types import GripperSpec

    grip = GripperSpec()
    T = grip.motion_time(w0, w1)
    assert grip.move_time(w0, w1) == pytest.approx(T + grip.settle_s)
    t = np.arange(-0.01, T + 0.01, 1e-3)
    w = grip.opening_at(w0, w1, t)
    assert w[0] == w0 and grip.opening_at(w0, w1, [T])[0] == pytest.approx(w1, abs=1e-12)
    assert np.all(np.diff(w) * np.sign(w1 - w0) >= -1e-15)  # monotone
    assert np.abs(np.diff(w)).max(initial=0.0) / 1e-3 <= grip.speed * (1 + 1e-9)
    assert np.abs(np.diff(w, 2)).max(initial=0.0) / 1e-6 <= grip.acceleration * (1 + 1e-6)
    if abs(w1 - w0) >= grip.speed ** 2 / grip.acceleration:  # it reaches the speed
        assert T == pytest.approx(abs(w1 - w0) / grip.speed + grip.speed / grip.acceleration)
