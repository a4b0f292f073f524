"""Reading a YAML input file and checking its values, with one clear message per bad value.

:func:`read_yaml` reads a file that must hold a mapping (``yaml.SafeLoader`` semantics, a
duplicate key is an error); :class:`Checker` turns its loosely typed nodes into checked
Python values. Every failure raises the given error class (:class:`~.exceptions.PlanError`
or :class:`~.exceptions.RobotFileError`) as ``file: key.path: what is expected (got value)``;
an unknown key comes with the closest valid one suggested.
"""

from __future__ import annotations

import difflib
import logging
import math
import numbers
from pathlib import Path
from typing import NoReturn

import numpy as np
import yaml

from ..exceptions import PlanError, RobotFileError
from .plan_types import PoseSpec

logger = logging.getLogger(__name__)

_NUMBER_KINDS = {
    "any": "a number",
    "positive": "a positive number",
    "nonneg": "a non-negative number",
    "unit": "a number in [0, 1]",
}


def join_key(key_path: str, key: str | int) -> str:
    """``a.b`` + ``c`` -> ``a.b.c``; ``a`` + 2 -> ``a[2]``."""
    if isinstance(key, int):
        return f"{key_path}[{key}]"
    return f"{key_path}.{key}" if key_path else key


class Checker:
    """Turns loosely typed YAML nodes into checked Python values.

    Every failure raises ``error(file, key_path, expected, got)``.
    """

    def __init__(self, file: Path, error: type[PlanError] | type[RobotFileError]):
        self.file = file
        self.error = error

    def fail(self, key_path: str, expected: str, got: object = None) -> NoReturn:
        raise self.error(self.file, key_path, expected, got)

    # -- mappings and keys

    def mapping(self, node: object, key_path: str, keys: tuple[str, ...], what: str) -> dict:
        """Check that ``node`` is a mapping whose keys are all in ``keys``.

        ``None`` (a key given without a value) counts as an empty mapping, so that
        the missing keys are reported one by one.
        """
        if node is None:
            node = {}
        if not isinstance(node, dict):
            self.fail(key_path, f"{what}: a mapping with the keys {', '.join(keys)}", node)
        for k in node:
            if not isinstance(k, str):
                self.fail(join_key(key_path, str(k)), f"a key among {', '.join(keys)}", k)
            if k not in keys:
                hint = suggest(k, keys)
                hint = f"{hint} " if hint else ""
                self.fail(join_key(key_path, k), f"unknown key; {hint}valid keys: {', '.join(keys)}")
        return node

    def required(self, node: dict, key_path: str, key: str, what: str) -> object:
        if key not in node or node[key] is None:
            self.fail(join_key(key_path, key), f"required key missing: {what}")
        return node[key]

    # -- scalars

    def number(self, v: object, key_path: str, kind: str = "any", unit: str = "") -> float:
        """A finite real number (bools and numeric strings are refused)."""
        what = _NUMBER_KINDS[kind] + (f" ({unit})" if unit else "")
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            if isinstance(v, str) and _parses_as_float(v):
                what += "; write it with a decimal point, e.g. 1.0e-3: YAML reads 1e-3 as text"
            self.fail(key_path, what, v)
        x = float(v)
        if not math.isfinite(x):
            self.fail(key_path, what.replace("a ", "a finite ", 1), v)
        if (
            (kind == "positive" and not x > 0)
            or (kind == "nonneg" and not x >= 0)
            or (kind == "unit" and not 0 <= x <= 1)
        ):
            self.fail(key_path, what, v)
        return x

    def integer(self, v: object, key_path: str, minimum: int, maximum: int, what: str) -> int:
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            self.fail(key_path, what, v)
        if not minimum <= int(v) <= maximum:
            self.fail(key_path, what, v)
        return int(v)

    def text(self, v: object, key_path: str, what: str) -> str:
        if not isinstance(v, str) or not v.strip():
            self.fail(key_path, what, v)
        return v

    def choice(self, v: object, key_path: str, options: tuple[str, ...], note: str = "") -> str:
        """One of ``options``; the message suggests the closest ones, plus ``note``."""
        if not isinstance(v, str) or v not in options:
            hint = suggest(v, options, cutoff=0.5) if isinstance(v, str) else ""
            hint = "; ".join(h for h in (hint, note) if h)
            self.fail(key_path, f"one of {', '.join(options)}" + (f" ({hint})" if hint else ""), v)
        return v

    # -- vectors

    def vector(
        self, v: object, key_path: str, n: int, what: str, kind: str = "any", unit: str = ""
    ) -> tuple[float, ...]:
        """A list of ``n`` finite numbers; a bad element is reported as ``key_path[i]``."""
        if not isinstance(v, (list, tuple)) or len(v) != n:
            self.fail(key_path, what, v)
        return tuple(self.number(x, join_key(key_path, i), kind, unit) for i, x in enumerate(v))

    def direction(self, v: object, key_path: str, horizontal: bool = False) -> tuple[float, ...]:
        """A non-zero 3-vector, normalized to unit length (optionally with no z component)."""
        what = "a direction [x, y, z]" + (" in the table plane (z = 0)" if horizontal else "")
        d = np.array(self.vector(v, key_path, 3, what))
        if horizontal and d[2] != 0.0:
            self.fail(
                join_key(key_path, 2),
                "z = 0: a slide is horizontal (use translate to move up or down)",
                v[2],
            )
        norm = float(np.linalg.norm(d))
        if norm < 1e-9:
            self.fail(key_path, f"{what}, not the zero vector", v)
        if abs(norm - 1.0) > 1e-9:
            logger.debug("%s: %s: direction of length %.6g normalized", self.file, key_path, norm)
        return tuple(float(x) for x in d / norm)

    def pose(self, node: object, key_path: str, xyz_required: bool = True) -> PoseSpec:
        """``{xyz: [x, y, z] (m), rpy_deg: [roll, pitch, yaw] (deg)}`` -> :class:`PoseSpec` (rad)."""
        node = self.mapping(node, key_path, ("xyz", "rpy_deg"), "a pose")
        if xyz_required:
            self.required(node, key_path, "xyz", "a position [x, y, z] (m)")
        xyz = node.get("xyz", (0.0, 0.0, 0.0))
        rpy = node.get("rpy_deg", (0.0, 0.0, 0.0))
        return PoseSpec(
            xyz=self.vector(xyz, join_key(key_path, "xyz"), 3, "a position [x, y, z] (m)", unit="m"),
            rpy=tuple(
                math.radians(a)
                for a in self.vector(
                    rpy,
                    join_key(key_path, "rpy_deg"),
                    3,
                    "angles [roll, pitch, yaw] (deg)",
                    unit="deg",
                )
            ),
        )


def suggest(word: str, options: tuple[str, ...], cutoff: float = 0.6) -> str:
    """``did you mean 'x'?`` for the closest option(s) (difflib ratio), or ``""``."""
    scored = sorted(
        ((difflib.SequenceMatcher(None, word, o).ratio(), o) for o in options), reverse=True
    )
    best = [o for r, o in scored if r >= cutoff and r == scored[0][0]]
    if not best:
        return ""
    return "did you mean " + " or ".join(f"'{o}'" for o in sorted(best)) + "?"


def _parses_as_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def read_yaml(path: Path, error: type[PlanError] | type[RobotFileError], what: str) -> dict:
    """Read a YAML file that must hold a mapping; duplicate keys are an error."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(path, "", f"an existing {what}") from None
    except IsADirectoryError:
        raise error(path, "", f"a {what}, not a folder") from None
    except (OSError, UnicodeDecodeError) as e:
        raise error(path, "", f"a readable UTF-8 {what} ({type(e).__name__}: {e})") from None
    try:
        data = yaml.load(text, Loader=StrictLoader)  # a yaml.SafeLoader: safe_load semantics
    except DuplicateKey as e:
        raise error(path, "", f"each key once (duplicate key '{e.key}' on line {e.line})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        raise error(path, "", f"valid YAML ({where}{problem})") from None
    if data is None:
        raise error(path, "", f"a {what} with a mapping of keys (the file is empty)")
    if not isinstance(data, dict):
        raise error(path, "", f"a {what} with a mapping of keys at the top level", data)
    return data


class DuplicateKey(Exception):
    def __init__(self, key: object, line: int):
        super().__init__(f"duplicate key {key!r} on line {line}")
        self.key = key
        self.line = line


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses duplicate keys (the last one would win silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
            except TypeError:  # unhashable key: SafeLoader reports it
                break
            if dup:
                raise DuplicateKey(key, key_node.start_mark.line + 1)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)
