"""
Two arithmetic backends for the same control code.

The control law is written once against the small namespace below. ``SCALAR``
evaluates it on Python floats (a ROS node computing one robot per step, where
numpy's per-call overhead would dominate); ``NUMPY`` evaluates it on arrays of
shape ``(N,)`` (batched offline simulation). Both follow IEEE semantics: a
division by zero or an overflow gives ``inf``/``nan`` instead of raising, so
that a diverging run (the paper's literal law) can be detected rather than
crash. ``test_controllers.py::test_scalar_and_numpy_backends_agree`` checks that
the two backends agree.
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np

Num = Any  # a Python float (SCALAR) or a float64 ndarray (NUMPY)


class _Scalar:
    """Math on Python floats with IEEE inf/nan instead of exceptions."""

    name = 'scalar'
    pi = math.pi
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    atan = staticmethod(math.atan)
    sqrt = staticmethod(lambda x: math.sqrt(x) if x >= 0.0 else math.nan)

    @staticmethod
    def atan2(y: float, x: float) -> float:
        if math.isnan(y) or math.isnan(x):
            return math.nan
        return math.atan2(y, x)

    @staticmethod
    def exp(x: float) -> float:
        try:
            return math.exp(x)
        except OverflowError:
            return math.inf

    @staticmethod
    def power(x: float, a: float) -> float:
        try:
            return math.pow(x, a)
        except OverflowError:
            return math.inf
        except ValueError:
            return math.nan

    @staticmethod
    def div(a: float, b: float) -> float:
        try:
            return a / b
        except ZeroDivisionError:
            if a == 0.0 or math.isnan(a):
                return math.nan
            return math.copysign(math.inf, a) * math.copysign(1.0, b)

    @staticmethod
    def sign(x: float) -> float:
        if x > 0.0:
            return 1.0
        if x < 0.0:
            return -1.0
        return 0.0 if x == 0.0 else math.nan

    abs = staticmethod(abs)  # noqa: A003

    @staticmethod
    def where(cond: bool, a: float, b: float) -> float:
        return a if cond else b

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        if math.isnan(x):
            return x
        return lo if x < lo else hi if x > hi else x

    @staticmethod
    def minimum(a: float, b: float) -> float:
        return a if a < b else b

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return a if a > b else b

    @staticmethod
    def isfinite(x: float) -> bool:
        return math.isfinite(x)

    @staticmethod
    def asnum(x: float) -> float:
        return float(x)


_NP_CORE = getattr(np, '_core', None) or getattr(np, 'core', None)   # numpy 2.x, 1.x


class _Numpy:
    """Elementwise math on float64 arrays; warnings on inf/nan are silenced."""

    name = 'numpy'
    pi = math.pi
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan = staticmethod(np.arctan)
    atan2 = staticmethod(np.arctan2)
    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(np.exp)
    power = staticmethod(np.power)
    sign = staticmethod(np.sign)
    abs = staticmethod(np.abs)  # noqa: A003
    where = staticmethod(np.where)
    # the ufunc np.clip calls for float arrays, without its Python wrapper (same kernel)
    clip = staticmethod(getattr(getattr(_NP_CORE, 'umath', None), 'clip', np.clip))
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    isfinite = staticmethod(np.isfinite)

    @staticmethod
    def div(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return cast(np.ndarray, np.divide(a, b))

    @staticmethod
    def asnum(x: Any) -> np.ndarray:
        return np.asarray(x, dtype=np.float64)


SCALAR = _Scalar()
NUMPY = _Numpy()


def wrap_angle(ops: Any, a: Num) -> Num:
    """Wrap an angle [rad] to [-pi, pi) with the backend ``ops``."""
    return a - 2.0 * ops.pi * _floor(ops, (a + ops.pi) / (2.0 * ops.pi))


def _floor(ops: Any, x: Num) -> Num:
    if ops is SCALAR:
        return math.floor(x) if math.isfinite(x) else x
    return np.floor(x)


# a single value (a batch's parameter shared by every run): its truth is np.any's
_ONE_VALUE = (bool, int, float, np.generic)


def any_true(ops: Any, cond: Any) -> bool:
    """Whether ``cond`` holds anywhere (a float backend's bool, or any element of a batch)."""
    if ops is SCALAR or isinstance(cond, _ONE_VALUE):
        return bool(cond)
    return bool(cond.any()) if isinstance(cond, np.ndarray) else bool(np.any(cond))


def all_true(ops: Any, cond: Any) -> bool:
    """Whether ``cond`` holds everywhere."""
    if ops is SCALAR or isinstance(cond, _ONE_VALUE):
        return bool(cond)
    return bool(cond.all()) if isinstance(cond, np.ndarray) else bool(np.all(cond))
