"""Results of functions of arrays kept for their next call with the same inputs.

A grasp tried again, or a time law handed out again by :func:`retiming.retime_path`'s
memo, builds the same phases from the same samples: the forward kinematics, the path
error, the screw breaks and the torque fractions of those samples are then taken from
here instead of computed again. The key is the arrays' bytes (with shape and type) and the
other arguments' values; an object the function reads (a robot, a torque bound) is keyed
by identity and kept with the entry, so its id stays its own.
"""

from __future__ import annotations

import functools
from collections import OrderedDict

import numpy as np

__all__ = ["by_value"]


def _key(x):
    if isinstance(x, np.ndarray):
        return (x.shape, x.dtype.str, np.ascontiguousarray(x).tobytes())
    if isinstance(x, (bool, int, float, str, type(None))):
        return x
    raise TypeError(f"not keyed by value: {type(x).__name__}")


def by_value(size: int, owner: bool = False):
    """Decorator: the function's last ``size`` results by the values of its arguments
    (arrays and numbers, positional or by keyword; with ``owner`` the first argument by
    identity). An array result is handed out as a copy (callers may write to it); an
    argument that is neither is not keyed: the call is computed."""

    def wrap(fn):
        memo: OrderedDict = OrderedDict()

        @functools.wraps(fn)
        def cached(*args, **kwargs):
            rest = args[1:] if owner else args
            try:
                key = (tuple(_key(x) for x in rest),
                       tuple((k, _key(v)) for k, v in sorted(kwargs.items())))
            except TypeError:
                return fn(*args, **kwargs)
            if owner:
                key = (id(args[0]), key)
            hit = memo.get(key)
            if hit is not None and (not owner or hit[0] is args[0]):
                memo.move_to_end(key)
                out = hit[1]
            else:
                out = fn(*args, **kwargs)
                memo[key] = (args[0] if owner else None, out)
                while len(memo) > size:
                    memo.popitem(last=False)
            return out.copy() if isinstance(out, np.ndarray) else out

        cached.cache_clear = memo.clear
        return cached

    return wrap
