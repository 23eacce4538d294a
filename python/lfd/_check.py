"""Argument checks shared by every public entry point (one place, one set of messages).

The contract (``docs/reliability.md``): a wrong *type* raises :class:`TypeError`, a wrong *value*
or *shape* raises :class:`ValueError`, and both name the argument in backticks.

- Integers are Python or NumPy integers, never ``bool``; they must lie in ``[lo, hi]``, and ``hi``
  defaults to :data:`INT_MAX` (``2**63 - 1``), the largest count the core takes, so that an
  integer too large for the core is a ValueError here instead of an OverflowError there. Seeds
  take the whole unsigned 64-bit range.
- Reals are Python or NumPy real numbers (integers included, ``bool`` not).
- Arrays are converted to C-contiguous float64 *only* from booleans, integers and reals: complex,
  string, bytes, object (ragged or mixed) and other dtypes raise TypeError instead of being
  silently cast (``np.asarray(x, dtype=float)`` drops imaginary parts and parses strings).
"""

from __future__ import annotations

import functools
import inspect
import math
import numbers
from typing import Optional, Sequence, Union

import numpy as np

__all__ = [
    "INT_MAX",
    "SEED_MAX",
    "array",
    "integer",
    "real",
    "seed",
    "string",
    "threads",
]

INT_MAX = 2**63 - 1
"""Largest integer accepted for a count (the core's ``i64`` / ``usize``)."""

SEED_MAX = 2**64 - 1
"""Largest seed (the core's ``u64``)."""

_NUMERIC_KINDS = "biuf"  # bool, signed and unsigned integers, floating point


def _type_name(v) -> str:
    if isinstance(v, np.ndarray):
        return f"an array of dtype {v.dtype}"
    return type(v).__name__


def integer(name: str, v, lo: Optional[int] = 0, hi: int = INT_MAX, *, optional: bool = False):
    """``v`` as an ``int`` in ``[lo, hi]`` (``None`` passes through when ``optional``).

    Raises TypeError for a non-integer (``bool`` and integral floats included) and ValueError,
    naming ``name``, for a value out of range.
    """
    if v is None and optional:
        return None
    if type(v) is not int:  # the common case skips the ABC checks below (they cost ~1 us)
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Integral, np.integer)):
            raise TypeError(f"`{name}` must be an int, got {_type_name(v)}")
        v = int(v)
    if lo is not None and v < lo:
        raise ValueError(f"`{name}` must be >= {lo}, got {v}")
    if v > hi:
        raise ValueError(f"`{name}` must be <= {hi}, got {v}")
    return v


def seed(name: str, v) -> int:
    """A seed: an ``int`` in ``[0, 2**64 - 1]``."""
    return integer(name, v, 0, SEED_MAX)


def threads(name: str, v) -> Optional[int]:
    """A thread count: ``None`` (all cores) or an ``int`` >= 1 (the core caps it)."""
    return integer(name, v, 1, optional=True)


def real(
    name: str,
    v,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    optional: bool = False,
    finite: bool = True,
    lo_open: bool = False,
):
    """``v`` as a ``float`` (``None`` passes through when ``optional``).

    With ``finite`` (the default) NaN and infinities are rejected; ``lo`` and ``hi`` bound it
    (``lo_open``: strictly above ``lo``). Raises TypeError for a non-real, ValueError naming
    ``name`` otherwise (an integer too large for a float included).
    """
    if v is None and optional:
        return None
    if type(v) is float:  # the common case skips the ABC checks below (they cost ~1 us)
        x = v
    else:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Real, np.floating, np.integer)):
            raise TypeError(f"`{name}` must be a real number, got {_type_name(v)}")
        try:
            x = float(v)
        except OverflowError:
            raise ValueError(f"`{name}` is too large for a float, got {v}") from None
    bounded = lo != -math.inf or hi != math.inf
    if (
        (finite and not math.isfinite(x))
        or (bounded and math.isnan(x))
        or (lo_open and not x > lo)
        or x < lo
        or x > hi
    ):
        lower = "" if lo == -math.inf else (f" > {lo:g}" if lo_open else f" >= {lo:g}")
        upper = "" if hi == math.inf else f" <= {hi:g}"
        want = ("finite" if finite else "") + (" and" if finite and lower else "") + lower
        want += (" and" if want and upper else "") + upper
        raise ValueError(f"`{name}` must be{' ' + want.strip() if want else ''}, got {x}")
    return x


def string(name: str, v) -> str:
    """``v`` if it is a ``str`` (TypeError otherwise)."""
    if not isinstance(v, str):
        raise TypeError(f"`{name}` must be a str, got {_type_name(v)}")
    return v


def _from_objects(name: str, a: np.ndarray) -> np.ndarray:
    """An object array whose every element is a real number (e.g. ints beyond int64) as floats."""
    flat = a.reshape(-1)
    for x in flat:
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (numbers.Real, np.floating, np.integer)):
            raise TypeError(
                f"`{name}` must be an array of real numbers, got an object array holding "
                f"{type(x).__name__} (a ragged nested sequence or mixed types)"
            )
    try:
        return np.array([float(x) for x in flat], dtype=float).reshape(a.shape)
    except OverflowError:
        raise ValueError(f"`{name}` holds an integer too large for a float") from None


def array(
    name: str,
    v,
    ndim: Union[int, Sequence[int], None] = None,
    *,
    finite: bool = False,
    copy: bool = False,
) -> np.ndarray:
    """``v`` as a C-contiguous float64 array, without silent coercion.

    Parameters
    ----------
    name : str
        The argument's name, for the messages.
    v : array_like
        Booleans, integers or reals (lists, tuples, arrays, anything ``np.asarray`` takes).
    ndim : int or sequence of int, optional
        Allowed numbers of dimensions (ValueError otherwise).
    finite : bool, default False
        Reject NaN and infinities (ValueError).
    copy : bool, default False
        Always return a new array (never a view of ``v``).

    Raises
    ------
    TypeError
        Complex, string, bytes, object (ragged or mixed), datetime or structured input.
    ValueError
        A ragged nested sequence, a wrong number of dimensions or (``finite``) non-finite values.
    """
    if isinstance(v, (str, bytes)):
        raise TypeError(f"`{name}` must be an array of real numbers, got {type(v).__name__}")
    try:
        a = np.asarray(v)
    except (ValueError, TypeError, RecursionError) as e:  # ragged nesting, bad __array__
        raise ValueError(f"`{name}` must be a rectangular array of real numbers ({e})") from None
    kind = a.dtype.kind
    if kind == "O":
        a = _from_objects(name, a)
    elif kind == "c":
        raise TypeError(f"`{name}` must be real, got complex values (dtype {a.dtype})")
    elif kind not in _NUMERIC_KINDS:
        raise TypeError(f"`{name}` must be an array of real numbers, got dtype {a.dtype}")
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if a.ndim not in allowed:
            want = " or ".join(f"{k}-D" for k in allowed)
            raise ValueError(f"`{name}` must be a {want} array, got ndim {a.ndim} (shape {a.shape})")
    if copy:
        a = np.array(a, dtype=np.float64, order="C", copy=True)
    else:
        a = np.ascontiguousarray(a, dtype=np.float64)
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` contains NaN or infinite values")
    return a


def store(obj, args: dict) -> None:
    """Stores an estimator's ``__init__`` arguments on it unchanged (scikit-learn's contract).

    Called as ``_check.store(self, locals())``, the first statement of an ``__init__`` with an
    explicit signature (which ``get_params`` and ``sklearn.base.clone`` read), so that ``locals()``
    holds only the arguments.
    """
    for name, value in args.items():
        if name not in ("self", "__class__"):
            setattr(obj, name, value)


class Params:
    """scikit-learn's ``get_params`` / ``set_params`` over the constructor's arguments.

    A subclass's ``__init__`` (explicit signature, no ``*args``) stores its arguments unchanged
    with :func:`store`; they are checked where they are used (``fit``, ...).
    """

    @classmethod
    @functools.cache
    def _param_names(cls) -> tuple:
        return tuple(inspect.signature(cls.__init__).parameters)[1:]

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's arguments, as given (``deep`` is unused)."""
        return {k: getattr(self, k) for k in self._param_names()}

    def set_params(self, **params):
        """Sets constructor arguments (checked at the next use); returns ``self``."""
        names = self._param_names()
        for k, v in params.items():
            if k not in names:
                name = type(self).__name__
                raise ValueError(f"invalid parameter `{k}` for {name}; valid: {', '.join(names)}")
            setattr(self, k, v)
        return self
