"""path_error's pruned nearest segments against the distance to every segment."""

import numpy as np
import pytest

from regrasp_exec.timing import phases
from regrasp_exec.timing.phases import _exp3, _log3, path_error


def _every_segment(tcp, ref):
    """The TCP's largest distance (m, rad) from the polyline, every segment computed."""
    p = tcp[:, :3, 3]
    a, b = ref[:-1, :3, 3], ref[1:, :3, 3]
    if len(ref) == 1:
        a, b = ref[:, :3, 3], ref[:, :3, 3]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    ap = p[:, None, :] - a[None, :, :]
    lam = np.clip(np.einsum("tkj,kj->tk", ap, ab) / L2, 0.0, 1.0)
    proj = a[None] + lam[..., None] * ab[None]
    d = np.linalg.norm(p[:, None, :] - proj, axis=2)
    k = np.argmin(d, axis=1)
    n = np.arange(len(p))
    Ra = ref[k, :3, :3]
    Rb = ref[np.minimum(k + 1, len(ref) - 1), :3, :3]
    R = Ra @ _exp3(lam[n, k][:, None] * _log3(np.swapaxes(Ra, 1, 2) @ Rb))
    rot = np.linalg.norm(_log3(np.swapaxes(R, 1, 2) @ tcp[:, :3, :3]), axis=1)
    return float(d[n, k].max()), float(rot.max())


def _poses(p, w):
    M = np.tile(np.eye(4), (len(p), 1, 1))
    M[:, :3, :3] = _exp3(w)
    M[:, :3, 3] = p
    return M


def _case(rng, K, T, loop: bool):
    """A reference polyline of K poses (a loop that comes back near itself, or a random
    walk) and T poses near it (densely along it, with noise)."""
    s = np.linspace(0.0, 1.0, K)
    if loop:
        p = np.stack([0.2 * np.cos(4 * np.pi * s), 0.2 * np.sin(4 * np.pi * s),
                      0.01 * s], axis=1)
    else:
        p = np.cumsum(rng.normal(0.0, 0.01, (K, 3)), axis=0)
    w = np.cumsum(rng.normal(0.0, 0.02, (K, 3)), axis=0)
    ref = _poses(p, w)
    u = np.sort(rng.uniform(0.0, K - 1, T))
    i = np.minimum(u.astype(int), K - 2)
    f = (u - i)[:, None]
    tcp = _poses(p[i] * (1 - f) + p[i + 1] * f + rng.normal(0.0, 2e-4, (T, 3)),
                 w[i] * (1 - f) + w[i + 1] * f + rng.normal(0.0, 1e-3, (T, 3)))
    return tcp, ref


@pytest.mark.parametrize("seed", range(12))
def test_the_same_numbers_as_every_segment(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(2, 160))
    tcp, ref = _case(rng, K, int(rng.integers(1, 700)), loop=seed % 3 == 0)
    assert path_error(tcp, ref) == _every_segment(tcp, ref)


def test_far_points_and_a_single_pose():
    rng = np.random.default_rng(5)
    tcp, ref = _case(rng, 90, 300, loop=True)
    tcp[::7, :3, 3] += rng.normal(0.0, 0.3, (len(tcp[::7]), 3))  # far off the path
    assert path_error(tcp, ref) == _every_segment(tcp, ref)
    assert path_error(tcp, ref[:1]) == _every_segment(tcp, ref[:1])


def test_a_bound_that_prunes_the_nearest_segment_fails(monkeypatch):
    """With the spheres' radii too small, runs that hold the nearest segment are left out:
    the answer changes (the bounds are what keeps it exact)."""
    rng = np.random.default_rng(3)
    tcp, ref = _case(rng, 120, 500, loop=False)
    want = _every_segment(tcp, ref)
    assert path_error(tcp, ref) == want
    runs = phases._runs
    monkeypatch.setattr(phases, "_runs", lambda a, b: (lambda c, r, k: (c, 0.0 * r, k))(
        *runs(a, b)))
    path_error.cache_clear()  # (the answer above is kept for the same samples)
    assert path_error(tcp, ref) != want
    path_error.cache_clear()
