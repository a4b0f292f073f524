"""Lazy re-exports for the stage packages.

A stage package (``regrasp_exec.plan``, ``regrasp_exec.kinematics``, ...) names its public
interface in its ``__init__`` without importing its modules: ``regrasp_exec.collision.check_path``
imports :mod:`regrasp_exec.collision.check` (and coal) on first use, so that importing one
stage never pulls in the heavy libraries of its siblings.
"""

from __future__ import annotations

import importlib


def lazy_exports(package: str, modules: dict[str, tuple[str, ...]]):
    """``(__all__, __getattr__, __dir__)`` for ``package`` re-exporting ``modules``' names.

    Args:
        package: The package's ``__name__``.
        modules: Its module names (relative) and the public names each exports.
    """
    where = {}
    for module, names in modules.items():
        for name in names:
            if name in where:
                raise ValueError(f"{package}: {name} exported by {where[name]} and {module}")
            where[name] = module

    def __getattr__(name: str):
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__():
        return sorted(set(where) | set(modules))

    return sorted(where), __getattr__, __dir__
