"""Antipodal grasp candidates on the grip faces of the object's bounding box.

:func:`make_candidates` puts a grid of contact cells on each pair of opposite faces the
fingers can close on (the box's width within the gripper's opening); a cell is
``supported`` when the object's points (the cloud, or the primitive's surface) lie on
both faces there. Stage 4 of the pipeline with :mod:`.grasp_metric`, which evaluates
the metric on these candidates.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import CloudError

log = logging.getLogger(__name__)

__all__ = ["FACE_TOLERANCE", "Candidates", "make_candidates"]

FACE_TOLERANCE = 0.01
"""A cloud point supports a face cell when it is within this distance (m) of the face plane."""


@dataclass(frozen=True, eq=False)
class Candidates:
    """Antipodal contact pairs on the grip faces of the bounding box (body frame).

    Candidate ``i`` has contact 0 on the ``+axis`` face (inward normal ``-e_axis``)
    and contact 1 on the ``-axis`` face (inward normal ``+e_axis``). Candidates are
    ordered by closing axis (0, 1, 2), then row-major over the face grid.

    Attributes:
        contacts_body: (N, 2, 3) contact points in the box frame (m).
        normals_body: (N, 2, 3) inward unit normals in the box frame.
        axis: (N,) closing-axis index 0/1/2.
        cell: (N, 2) in-face cell indices along the other two axes, in increasing axis order.
        shape: Grid shape ``(n_b, n_c)`` per closing axis (only grip-face pairs appear).
        width: (N,) face separation (m).
        supported: (N,) True where the cloud has a point in the cell on either face.
        grid: Requested cell size (m).
        extents: (3,) box extents (m).
    """

    contacts_body: np.ndarray
    normals_body: np.ndarray
    axis: np.ndarray
    cell: np.ndarray
    shape: dict[int, tuple[int, int]]
    width: np.ndarray
    supported: np.ndarray
    grid: float = 0.01
    extents: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.axis.shape[0])

    @property
    def n(self) -> int:
        """Number of candidates."""
        return len(self)


def _cells_per_side(length: float, grid: float) -> int:
    """``ceil(length / grid)`` robust to round-off (0.06 / 0.01 -> 6), at least 1."""
    return max(1, math.ceil(round(length / grid, 9)))


def make_candidates(
    extents: np.ndarray,
    points_body: np.ndarray,
    max_opening: float,
    grid: float = 0.01,
    *,
    file: str | Path = "object",
    key_path: str = "object.size",
) -> Candidates:
    """Antipodal candidate contact pairs on the object's bounding box (DESIGN.md section 4).

    Every pair of opposite faces whose separation is at most ``max_opening`` is a
    grip-face pair. Each grip face is cut into ``ceil(L / grid)`` equal cells per
    side of length ``L``; a candidate is the pair of cell centres at the same
    in-face coordinates on the two faces. It is supported when at least one cloud
    point lies in that cell (in-face coordinates) within :data:`FACE_TOLERANCE` of
    either face plane.

    Args:
        extents: (3,) box extents in its body frame (m); the box centre is the origin.
        points_body: (P, 3) cloud points in the box frame (m); may be empty.
        max_opening: Largest gripper opening (m).
        grid: Cell size (m).
        file: File named in the error (the plan file, by the executive).
        key_path: Key path named in the error.

    Returns:
        The candidates.

    Raises:
        CloudError: When no pair of opposite faces fits in the gripper.
        ValueError: On a non-positive grid or extents.
    """
    ext = np.asarray(extents, dtype=float).reshape(3)
    if not (grid > 0 and np.all(ext > 0) and np.all(np.isfinite(ext))):
        raise ValueError(f"grid ({grid}) and extents ({ext.tolist()}) must be positive")
    pts = np.asarray(points_body, dtype=float).reshape(-1, 3)
    grip_axes = [a for a in range(3) if ext[a] <= max_opening + 1e-12]
    if not grip_axes:
        raise CloudError(
            file,
            key_path,
            f"an object narrower than the gripper opening ({max_opening:g} m) "
            "on at least one pair of faces",
            tuple(round(float(e), 4) for e in ext),
        )
    contacts, normals, axes, cells, widths, supported = [], [], [], [], [], []
    shape: dict[int, tuple[int, int]] = {}
    for a in grip_axes:
        b, c = (k for k in range(3) if k != a)
        nb, nc = _cells_per_side(ext[b], grid), _cells_per_side(ext[c], grid)
        shape[a] = (nb, nc)
        db, dc = ext[b] / nb, ext[c] / nc
        ib, ic = np.meshgrid(np.arange(nb), np.arange(nc), indexing="ij")
        ib, ic = ib.ravel(), ic.ravel()
        n = ib.size
        p0 = np.zeros((n, 3))
        p0[:, a] = ext[a] / 2
        p0[:, b] = -ext[b] / 2 + (ib + 0.5) * db
        p0[:, c] = -ext[c] / 2 + (ic + 0.5) * dc
        p1 = p0.copy()
        p1[:, a] = -ext[a] / 2
        n0 = np.zeros(3)
        n0[a] = -1.0
        contacts.append(np.stack([p0, p1], axis=1))
        normals.append(np.broadcast_to(np.stack([n0, -n0]), (n, 2, 3)).copy())
        axes.append(np.full(n, a, dtype=int))
        cells.append(np.stack([ib, ic], axis=1))
        widths.append(np.full(n, ext[a]))
        supported.append(_support_mask(pts, ext, a, b, c, nb, nc, db, dc))
    cand = Candidates(
        contacts_body=np.concatenate(contacts),
        normals_body=np.concatenate(normals),
        axis=np.concatenate(axes),
        cell=np.concatenate(cells).astype(int),
        shape=shape,
        width=np.concatenate(widths),
        supported=np.concatenate(supported),
        grid=float(grid),
        extents=ext.copy(),
    )
    log.debug(
        "candidates: %d (%d supported), grip axes %s, shape %s",
        len(cand),
        int(cand.supported.sum()),
        grip_axes,
        shape,
    )
    return cand


def _support_mask(
    pts: np.ndarray,
    ext: np.ndarray,
    a: int,
    b: int,
    c: int,
    nb: int,
    nc: int,
    db: float,
    dc: float,
) -> np.ndarray:
    """(nb*nc,) bool: cells of the face pair along ``a`` with a cloud point near either face."""
    mask = np.zeros((nb, nc), dtype=bool)
    if pts.shape[0] == 0:
        return mask.ravel()
    near = np.abs(np.abs(pts[:, a]) - ext[a] / 2) <= FACE_TOLERANCE
    q = pts[near]
    tol = 1e-9
    ub = (q[:, b] + ext[b] / 2) / db
    uc = (q[:, c] + ext[c] / 2) / dc
    inside = (ub >= -tol) & (ub <= nb + tol) & (uc >= -tol) & (uc <= nc + tol)
    ib = np.clip(np.floor(ub[inside]).astype(int), 0, nb - 1)
    ic = np.clip(np.floor(uc[inside]).astype(int), 0, nc - 1)
    mask[ib, ic] = True
    return mask.ravel()
