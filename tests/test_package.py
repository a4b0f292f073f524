"""The package's shape: stage packages in pipeline order, each importing only earlier stages
(DESIGN.md 2, 8), no import cycle, public names that resolve."""

from __future__ import annotations

import ast
import importlib

import pytest

from .conftest import REPO

PKG = REPO / "regrasp_exec"
# The pipeline order (DESIGN.md section 2): a stage (a package, or a top-level module) may import
# only the stages before it, and its own modules.
STAGES = [
    "exceptions", "_lazy", "plan", "perception", "metric", "kinematics", "grasps", "collision",
    "motion", "timing", "report", "visualization", "executive", "physics", "execution", "suite", "cli",
]
TOP_LEVEL_MODULES = sorted(p.stem for p in PKG.glob("*.py") if p.stem != "__init__")
PACKAGES = sorted(p.parent.name for p in PKG.glob("*/__init__.py"))


def _module_name(path) -> str:
    rel = path.relative_to(PKG).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = sorted(_module_name(p) for p in PKG.glob("**/*.py") if "__pycache__" not in p.parts
                 and p != PKG / "__init__.py")


def _imports(path) -> set[str]:
    """The modules (dotted, under regrasp_exec) that the file imports anywhere in it."""
    mod = _module_name(path)
    package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[: len(package) - node.level + 1]
            target = base + (node.module.split(".") if node.module else [])
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("regrasp_exec"):
            target = node.module.split(".")[1:]
        else:
            continue
        names = [a.name for a in node.names]
        subs = [".".join(target + [n]) for n in names]
        found = [m for m in subs if m in MODULES]
        out.update(found if found else [".".join(target)])
    return out - {""}


def _stage(module: str) -> str:
    return module.split(".")[0]


def test_every_stage_is_in_the_pipeline_order():
    assert sorted(STAGES) == sorted(TOP_LEVEL_MODULES + PACKAGES)


def test_top_level_holds_few_modules():
    """The folder reads as the pipeline: stage packages, and at most 8 modules beside them."""
    assert len(TOP_LEVEL_MODULES) <= 8, TOP_LEVEL_MODULES
    assert len(PACKAGES) >= 10, PACKAGES


SOURCES = sorted(p for p in PKG.glob("**/*.py") if "__pycache__" not in p.parts and p != PKG / "__init__.py")


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: _module_name(p))
def test_stage_imports_only_earlier_stages(path):
    module = _module_name(path)
    earlier = set(STAGES[: STAGES.index(_stage(module))])
    later = {m for m in _imports(path) if _stage(m) not in earlier | {_stage(module)}}
    assert not later, f"{module} imports later stages {sorted(later)}"


def test_no_import_cycle():
    """Between modules, counting the imports inside functions too."""
    graph = {_module_name(p): _imports(p) for p in SOURCES}
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for n in sorted(graph.get(m, ())):
            if n == m or n not in graph:
                continue
            # a package's __init__ re-exporting its own modules is not a cycle of theirs
            if n == m.rsplit(".", 1)[0] or m == n.rsplit(".", 1)[0]:
                continue
            if state.get(n) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack + [m, n]))
            if n not in state:
                visit(n, stack + [m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])


def test_only_the_executive_wires_the_motion_stages():
    """The planners (carry, transit, certify, ...) and the phase builders use the motion stages;
    only the executive puts the planners together."""
    wiring = {"kinematics.ik", "kinematics.ik_step", "collision.check", "collision.densify",
              "collision.swept_reach", "timing.topp", "timing.path_geometry", "timing.trajectory",
              "timing.ruckig_law", "timing.retiming", "grasps.approach_geometry", "grasps.grasp_poses"}
    planners = {"motion.carry", "motion.smoothing", "motion.relax", "motion.transit", "motion.certify",
                "grasps.reach", "timing.phases", "timing.phase_timing", "timing.transit_timing",
                "grasps.grasp_screen", "motion.certificates", "kinematics.ik_path", "grasps.free_angle",
                "grasps.angle_windows",
                "kinematics.ik_batch", "kinematics.self_motion"}
    users = {_module_name(p) for p in SOURCES if wiring & _imports(p)} - wiring
    assert {_stage(m) for m in users - planners} <= {"executive", "visualization"}, users - planners
    searches = {"motion.carry", "motion.transit", "motion.certify", "grasps.reach"}
    users = {_module_name(p) for p in SOURCES if searches & _imports(p)}
    assert {_stage(m) for m in users - planners} <= {"executive"}, users - planners


@pytest.mark.parametrize("module", MODULES)
def test_public_names_resolve(module):
    mod = importlib.import_module(f"regrasp_exec.{module}")
    for name in getattr(mod, "__all__", []):
        assert hasattr(mod, name), f"regrasp_exec.{module}.__all__ names missing {name}"


@pytest.mark.parametrize("package", [p for p in PACKAGES if p not in ("executive", "visualization")])
def test_stage_package_says_what_it_takes_and_gives(package):
    """Each stage package's docstring names its input and output, and it exports its names
    without importing its modules (importing one stage loads none of its siblings' libraries)."""
    import subprocess
    import sys

    mod = importlib.import_module(f"regrasp_exec.{package}")
    doc = mod.__doc__ or ""
    assert "Takes:" in doc and "Gives:" in doc, package
    assert mod.__all__, package
    code = (f"import sys, regrasp_exec.{package} as p; "
            f"print(sorted(m for m in sys.modules if m.startswith('regrasp_exec.{package}.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_library_code_never_prints():
    for path in PKG.glob("**/*.py"):
        if path.name == "cli.py" and path.parent == PKG:
            continue
        tree = ast.parse(path.read_text())
        prints = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call)
                  and isinstance(n.func, ast.Name) and n.func.id == "print"]
        assert not prints, f"{path.relative_to(PKG)} prints at lines {prints}"


def test_yaml_is_loaded_safely():
    """safe_load everywhere; yaml_input.py's one yaml.load uses a SafeLoader subclass
    (duplicate keys)."""
    import yaml

    from regrasp_exec.plan import yaml_input

    assert issubclass(yaml_input.StrictLoader, yaml.SafeLoader)
    for path in list(PKG.glob("**/*.py")) + list((REPO / "tools").glob("*.py")):
        text = path.read_text()
        if path.name == "yaml_input.py":
            text = text.replace("yaml.load(text, Loader=StrictLoader)", "")
        assert "yaml.load(" not in text and "unsafe_load" not in text, path
