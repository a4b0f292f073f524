"""The package's shape: public names resolve, stages import only earlier stages (DESIGN.md 2, 8)."""

from __future__ import annotations

import ast
import importlib

import pytest

from .conftest import REPO

PKG = REPO / "regrasp_exec"
# The pipeline order (DESIGN.md section 2); a module may import only modules before it.
ORDER = [
    "exceptions", "plan_types", "yaml_input", "robot_file", "plan", "screws", "bounding_box", "camera", "primitives", "scene", "point_cloud",
    "candidates", "metric_model", "metric_conic", "cone_algebra", "conic_ipm", "metric_fast",
    "metric_reference", "grasp_metric", "regions", "partition",
    "approach_geometry", "grasp_poses", "sclerp", "robots", "ik_step", "ik", "ik_path", "collision_scene", "densify", "swept_reach", "collision", "hand_check", "topp", "path_geometry",
    "trajectory", "ruckig_law", "retiming", "axis_ik", "certify", "reach", "carry",
    "smoothing", "relax",
    "transit", "grasp_order", "grasp_screen", "certificates", "phases", "phase_timing", "fingers", "transit_timing",
    "report_data", "report_plots", "report_pool", "report_render", "report", "visualization",
    "executive", "sim_model", "simulate", "export", "segmentation", "tasks", "sweep_summary", "sweep", "cli",
]
# A stage is a module (plan.py) or a subpackage of modules (executive/), one stage of ORDER.
MODULES = sorted([p.stem for p in PKG.glob("*.py") if p.stem != "__init__"]
                 + [p.parent.name for p in PKG.glob("*/__init__.py")])


def _files(module: str) -> list:
    """The source files of a stage: its module, or every module of its subpackage."""
    single = PKG / f"{module}.py"
    return [single] if single.exists() else sorted((PKG / module).glob("*.py"))


def _package_imports(module: str) -> set[str]:
    """The stages ``module`` imports (inside a subpackage, its own modules count as itself)."""
    out = set()
    for path in _files(module):
        top = 1 if path.parent == PKG else 2  # the relative level that names a stage
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == top:
                if node.module:
                    out.add(node.module.split(".")[0])
                else:
                    out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and 0 < node.level < top:
                out.add(module)
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("regrasp_exec"):
                parts = node.module.split(".")
                out.update([parts[1]] if len(parts) > 1 else [a.name for a in node.names])
    return out


def test_every_module_is_in_the_pipeline_order():
    assert sorted(ORDER) == MODULES


@pytest.mark.parametrize("module", MODULES)
def test_stage_imports_only_earlier_stages(module):
    earlier = set(ORDER[: ORDER.index(module)])
    later = _package_imports(module) - earlier - {module}
    assert not later, f"{module} imports later stages {sorted(later)}"


def test_only_the_executive_wires_the_motion_stages():
    """The planners (carry, transit, certify) and the phase builder use the motion stages;
    only the executive puts the planners together."""
    wiring = {"ik", "ik_step", "collision", "densify", "swept_reach", "topp", "path_geometry", "trajectory",
              "ruckig_law", "retiming", "approach_geometry", "grasp_poses"}
    planners = {"carry", "smoothing", "relax", "transit", "certify", "reach", "phases", "phase_timing",
                "transit_timing", "grasp_screen", "certificates", "ik_path"}
    users = {m for m in MODULES if wiring & _package_imports(m)} - wiring
    assert users <= {"executive", "visualization"} | planners, users
    searches = {"carry", "transit", "certify", "reach"}
    assert {m for m in MODULES if searches & _package_imports(m)} - planners <= {"executive"}


@pytest.mark.parametrize("module", MODULES)
def test_public_names_resolve(module):
    mod = importlib.import_module(f"regrasp_exec.{module}")
    for name in getattr(mod, "__all__", []):
        assert hasattr(mod, name), f"regrasp_exec.{module}.__all__ names missing {name}"


def test_library_code_never_prints():
    for module in MODULES:
        if module == "cli":
            continue
        for path in _files(module):
            tree = ast.parse(path.read_text())
            prints = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call)
                      and isinstance(n.func, ast.Name) and n.func.id == "print"]
            assert not prints, f"{path.relative_to(PKG)} prints at lines {prints}"


def test_yaml_is_loaded_safely():
    """safe_load everywhere; yaml_input.py's one yaml.load uses a SafeLoader subclass
    (duplicate keys)."""
    import yaml

    from regrasp_exec import yaml_input

    assert issubclass(yaml_input.StrictLoader, yaml.SafeLoader)
    for path in list(PKG.glob("**/*.py")) + list((REPO / "tools").glob("*.py")):
        text = path.read_text()
        if path.name == "yaml_input.py":
            text = text.replace("yaml.load(text, Loader=StrictLoader)", "")
        assert "yaml.load(" not in text and "unsafe_load" not in text, path
