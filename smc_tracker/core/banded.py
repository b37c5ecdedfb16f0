"""
Linear-time solvers of banded systems (no n x n matrix).

:func:`block_tridiagonal` solves a block-tridiagonal system by cyclic
reduction: the natural spline of the plan timing and the clamped spline of
the waypoints (tridiagonal, 1 x 1 blocks) and the Whittaker filter
(pentadiagonal, 2 x 2 blocks) use it, so their cost is linear in the points.
"""

from __future__ import annotations

import numpy as np

__all__ = ['block_tridiagonal']


def block_tridiagonal(sub: np.ndarray, diag: np.ndarray, sup: np.ndarray,
                      rhs: np.ndarray) -> np.ndarray:
    """
    Solve a block-tridiagonal system by cyclic reduction: O(n) work, no Python loop over n.

    ``sub``, ``diag``, ``sup``: (N, m, m) blocks, block row k reading
    ``sub[k] X[k-1] + diag[k] X[k] + sup[k] X[k+1] = rhs[k]`` (``sub[0]``
    and ``sup[-1]`` zero); ``rhs``: (N, m, r). Each level eliminates the odd
    block rows with their even neighbours (halving the system), the odd
    unknowns are solved recursively and the even ones substituted back.
    Stable without pivoting for the symmetric positive definite and the
    diagonally dominant matrices it is used for here.
    """
    big = len(diag)
    if big == 1:
        return np.linalg.solve(diag, rhs)
    m = diag.shape[1]
    eye, zero = np.eye(m)[None], np.zeros((1, m, m))
    # one decoupled identity row at the end: every odd row has both neighbours
    a = np.concatenate([sub, zero])
    b = np.concatenate([diag, eye])
    c = np.concatenate([sup, zero])
    d = np.concatenate([rhs, np.zeros((1,) + rhs.shape[1:])])
    odd = np.arange(1, big, 2)
    inv_lo = np.linalg.inv(b[odd - 1])
    inv_hi = np.linalg.inv(b[odd + 1])
    alpha = -a[odd] @ inv_lo
    gamma = -c[odd] @ inv_hi
    x_odd = block_tridiagonal(alpha @ a[odd - 1],
                              b[odd] + alpha @ c[odd - 1] + gamma @ a[odd + 1],
                              gamma @ c[odd + 1],
                              d[odd] + alpha @ d[odd - 1] + gamma @ d[odd + 1])
    x = np.zeros((big + 2,) + rhs.shape[1:])     # x[k + 1] = X[k], zeros around
    x[odd + 1] = x_odd
    even = np.arange(0, big, 2)
    x[even + 1] = np.linalg.solve(b[even], d[even] - a[even] @ x[even] - c[even] @ x[even + 2])
    return x[1:big + 1]
