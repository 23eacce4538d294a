"""Shared pieces of the fuzz suite: the property every call must satisfy, and input strategies.

The property (``check``): a call either returns, and then every float it returns is finite
whenever every float it was given was finite, or it raises one of ``ALLOWED`` (ValueError,
TypeError, MemoryError, lfd.LfdError and their subclasses). Any other exception (OverflowError,
RecursionError, IndexError, pyo3's PanicException, which is a BaseException) fails the test.
"""

from __future__ import annotations

import math
import os

import numpy as np
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import lfd

LONG = os.environ.get("LFD_FUZZ") == "long"
ALLOWED = (ValueError, TypeError, MemoryError, lfd.LfdError)


def examples(ci: int):
    """Settings with ``ci`` examples in the ci profile and at least 2000 in the long one."""
    return settings(max_examples=max(2000, ci) if LONG else ci)


class Escaped(AssertionError):
    pass


def call(f, *args, **kwargs):
    """``(True, result)`` or ``(False, exception)`` for an allowed exception; fails otherwise."""
    try:
        return True, f(*args, **kwargs)
    except ALLOWED as e:
        return False, e
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: B036 - PanicException is a BaseException
        raise Escaped(f"{type(e).__module__}.{type(e).__qualname__} escaped: {e!r}") from e


def floats_in(x) -> list:
    """Every float inside ``x`` (arrays, sequences, dicts, lfd objects with array attributes)."""
    out = []

    def walk(v, depth=0):
        if depth > 6:
            return
        if isinstance(v, (bool, np.bool_)):
            return
        if isinstance(v, (float, np.floating)):
            out.append(float(v))
        elif isinstance(v, np.ndarray):
            if v.dtype.kind in "fc":
                out.extend(np.asarray(v, dtype=complex if v.dtype.kind == "c" else float).ravel().tolist())
        elif isinstance(v, dict):
            for w in v.values():
                walk(w, depth + 1)
        elif isinstance(v, (list, tuple)):
            for w in v:
                walk(w, depth + 1)
        elif isinstance(v, lfd.Plan):
            walk([v.path, v.offsets, v.commands], depth + 1)
        elif isinstance(v, lfd.Obstacle):
            walk(v.position, depth + 1)
        elif isinstance(v, lfd.Demo):
            walk([v.points, list(v.obstacles)], depth + 1)

    walk(x)
    return out


def all_finite(x) -> bool:
    return all(math.isfinite(abs(v)) for v in floats_in(x))


def check(f, *args, **kwargs):
    """The property: allowed exceptions only, and finite out for finite in. Returns ``call``'s."""
    ok, r = call(f, *args, **kwargs)
    if ok and all_finite((args, kwargs)):
        assert all_finite(r), f"non-finite output for finite input: {r!r}"
    return ok, r


# ---- strategies ------------------------------------------------------------------------------

SPECIAL = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e-300,
    5e-324,
    1e-8,
    1e6,
    1e155,
    1e300,
    1.7e308,
    math.inf,
    -math.inf,
    math.nan,
]
INT_EDGES = [-(2**63), -1, 0, 1, 2, 3, 10, 2**31, 2**63 - 1, 2**63, 2**64, 10**30, True]


def reals(moderate: bool = False):
    """Any float (NaN, infinities, extremes), or moderate ones (|x| <= 1e3) when ``moderate``."""
    if moderate:
        return st.floats(-1e3, 1e3, allow_nan=False, width=64)
    return st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True, width=64))


def ints(lo: int = -3, hi: int = 40):
    """Small ints, or one of the edges (negative, 2**63, 2**64, bool)."""
    return st.one_of(st.integers(lo, hi), st.sampled_from(INT_EDGES))


def arrays(shape=None, *, moderate=False, max_side=8, min_dims=0, max_dims=3, odd_dtypes=True):
    """Float arrays of any (or the given) shape; sometimes int, bool, complex, str or object ones."""
    shapes = hnp.array_shapes(min_dims=min_dims, max_dims=max_dims, min_side=0, max_side=max_side)
    shp = st.just(shape) if shape is not None else shapes
    floats = hnp.arrays(np.float64, shp, elements=reals(moderate))
    if not odd_dtypes:
        return floats
    odd = st.one_of(
        hnp.arrays(np.int64, shp, elements=st.integers(-5, 5)),
        hnp.arrays(np.bool_, shp),
        hnp.arrays(np.complex128, shp, elements=st.complex_numbers(max_magnitude=10, allow_nan=False)),
        hnp.arrays("U3", shp),
        st.builds(lambda a: a.astype(object), hnp.arrays(np.float64, shp, elements=reals(True))),
        st.sampled_from([None, "abc", b"xy", [[1.0, 2.0], [3.0]], {"a": 1}, [0.1, [1.0]], 3.0]),
    )
    return st.one_of(floats, floats, floats, odd)


def paths(p=2, min_len=2, max_len=30, moderate=True):
    """Smooth (T, p) paths, possibly with extreme scale and jitter."""

    @st.composite
    def build(draw):
        t = draw(st.integers(min_len, max_len))
        scale = draw(st.sampled_from([1.0, 1e-3, 0.1, 10.0]) if moderate else reals())
        s = np.linspace(0.0, 1.0, t)
        base = np.column_stack([s] + [np.sin((k + 1) * 2.0 * s) * 0.1 for k in range(p - 1)])
        jitter = draw(hnp.arrays(np.float64, (t, p), elements=st.floats(-1e-3, 1e-3)))
        with np.errstate(all="ignore"):
            return (base + jitter) * scale

    return build()
