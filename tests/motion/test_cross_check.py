"""The cross-check of a would-be certificate (motion/certificates.py): its other contact
pairs lie on the same two faces, inside their cells; what the bounds ruled out is not
searched again, what only the inverse kinematics ruled out is."""

from __future__ import annotations

import numpy as np
import pytest
import yaml


@pytest.fixture(scope="module")
def xxy(tmp_path_factory):
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.plan.parse import load_plan

    from ..grasps.test_free_angle import CHEEZIT_XXY

    p = tmp_path_factory.mktemp("xxy") / "xxy.yaml"
    p.write_text(yaml.safe_dump(CHEEZIT_XXY))
    return grasp_stages(load_plan(p), RunOptions(), {})


def test_the_other_pairs_are_on_the_faces_inside_their_cells(xxy):
    from regrasp_exec.motion.certificates import _shifted_pairs

    c = xxy.candidates
    ext = np.asarray(xxy.obj.box.extents, dtype=float)
    cells = np.flatnonzero(np.asarray(c.width) <= 0.08)
    pairs = _shifted_pairs(c, cells, ext)
    assert len(pairs.axis) == 4 * len(cells)
    src = np.asarray(c.contacts_body)[pairs.of_cell]
    for k in range(len(pairs.axis)):
        a = int(pairs.axis[k])
        b, cc = [d for d in range(3) if d != a]
        nb, nc = c.shape[a]
        d = pairs.contacts_body[k] - src[k]
        # both contacts moved together, within the face's plane, by a quarter cell each way
        assert np.allclose(d[0], d[1]) and abs(d[0, a]) < 1e-12
        assert np.isclose(abs(d[0, b]), ext[b] / nb / 4) and np.isclose(abs(d[0, cc]),
                                                                        ext[cc] / nc / 4)
        assert np.all(np.abs(pairs.contacts_body[k][:, [b, cc]]) <= ext[[b, cc]] / 2 + 1e-12)
        assert np.allclose(np.abs(pairs.contacts_body[k][:, a]), ext[a] / 2)
    # the four of a cell are distinct
    assert len(np.unique(np.round(pairs.contacts_body.reshape(len(pairs.axis), -1), 9),
                         axis=0)) == len(pairs.axis)


def test_the_cross_check_searches_again_only_what_the_ik_ruled_out(xxy, monkeypatch):
    """A first search whose targets the bounds ruled out (half) or the IK did (the other
    half): the dense search follows exactly the cells of the second half."""
    from regrasp_exec.grasps.free_angle import FreeFollow
    from regrasp_exec.motion import certificates

    ctx = certificates._context(xxy)
    cells = ctx.cells(0)[:6]
    T = 2 * len(cells)
    by_bounds = np.zeros(T, dtype=bool)
    by_bounds[: T // 2] = True
    first = FreeFollow(np.repeat(cells, 2), np.tile([1.0, -1.0], len(cells)),
                       np.zeros(T, bool), np.zeros(T, bool), np.full((T, 11), np.nan),
                       np.full((T, 11, 7), np.nan), 0, 16, 2.5, 0, by_bounds)
    seen = {}

    def follow(self, i, step_deg, restarts, seed, cells=None):
        seen["cells"] = np.asarray(cells)
        return None

    monkeypatch.setattr(certificates._Context, "follow", follow)
    monkeypatch.setattr(certificates._Context, "follow_shifted",
                        lambda self, i, r, seed: (None, certificates._shifted_pairs(
                            xxy.candidates, np.zeros(0, int), xxy.obj.box.extents)))
    out = certificates._cross_checked(ctx, 0, "would-be", [], first)
    assert np.array_equal(seen["cells"], np.unique(first.cells[T // 2:]))
    assert out.text is not None and out.text.startswith("would-be; cross-checked")
