"""Common fixtures: the repository, its real partial scans, the Panda description."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CLOUDS = REPO / "plans" / "data" / "partial_point_cloud"  # the real scans, in the repository


def load_tool(name: str):
    """The module of ``tools/<name>.py`` (the tools are scripts, not a package), e.g. the
    outside search of tools/refute_certificates.py, which shares no code with the package."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def clouds_dir() -> Path:
    if not CLOUDS.is_dir():
        pytest.fail(f"real scans expected in {CLOUDS} (part of the repository)")
    return CLOUDS


@pytest.fixture(scope="session")
def panda_spec():
    from regrasp_exec.plan.parse import load_robot_spec

    return load_robot_spec(REPO / "robots" / "panda.yaml")


@pytest.fixture(scope="session")
def panda(panda_spec):
    from regrasp_exec.kinematics.robots import load_robot

    return load_robot(panda_spec)
