"""Continuous-time LQR with numpy only: the algebraic Riccati equation solved once.

``lqr(A, B, Q, R)`` returns what ``control.lqr`` returns (K, the Riccati solution S
and the closed-loop eigenvalues) for a stabilisable, detectable system, so that the
agent need not import python-control and scipy at run time (about 100 MB of RSS
per agent process). tests/test_lqr.py pins it to ``control.lqr``.

The method: the stable invariant subspace of the Hamiltonian matrix
H = [[A, -B R^-1 B^T], [-Q, -A^T]] gives S = U2 U1^-1 (Laub 1979), refined by
Newton-Kleinman steps, each a Lyapunov equation solved by vectorisation (the
systems here have a handful of states).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class RiccatiError(ValueError):
    """The Riccati equation has no stabilising solution for these matrices."""


def _check(a: Array, b: Array, q: Array, r: Array) -> None:
    n, m = b.shape
    if a.shape != (n, n):
        raise ValueError(f"A must be square with as many rows as B ({n}), got shape {a.shape}")
    if q.shape != (n, n):
        raise ValueError(f"Q must be {n}x{n}, got shape {q.shape}")
    if r.shape != (m, m):
        raise ValueError(f"R must be {m}x{m}, got shape {r.shape}")


def _lyapunov(a: Array, c: Array) -> Array:
    """X with A^T X + X A + C = 0, by vectorisation (n^2 unknowns)."""
    n = a.shape[0]
    eye = np.eye(n)
    op = np.kron(eye, a.T) + np.kron(a.T, eye)
    x = np.linalg.solve(op, -c.reshape(-1, order="F")).reshape((n, n), order="F")
    return 0.5 * (x + x.T)


def solve_care(a: Array, b: Array, q: Array, r: Array, *, refine: int = 2) -> Array:
    """The stabilising solution S of A^T S + S A - S B R^-1 B^T S + Q = 0."""
    a, b, q, r = (np.asarray(x, dtype=float) for x in (a, b, q, r))
    _check(a, b, q, r)
    n = a.shape[0]
    r_inv_bt = np.linalg.solve(r, b.T)
    g = b @ r_inv_bt
    h = np.block([[a, -g], [-q, -a.T]])
    eigvals, vecs = np.linalg.eig(h)
    stable = eigvals.real < 0.0
    if int(stable.sum()) != n:
        raise RiccatiError(
            f"the Hamiltonian has {int(stable.sum())} stable eigenvalues, not {n}: "
            "the system is not stabilisable or detectable with these weights"
        )
    u1, u2 = vecs[:n, stable], vecs[n:, stable]
    try:
        s = np.real(np.linalg.solve(u1.T, u2.T).T)  # U2 U1^-1
    except np.linalg.LinAlgError:
        raise RiccatiError(
            "the stable subspace of the Hamiltonian is degenerate: the system is not "
            "stabilisable or detectable with these weights"
        ) from None
    s = 0.5 * (s + s.T)
    for _ in range(refine):
        # Newton-Kleinman: S_next solves (A - G S)^T S_next + S_next (A - G S) + Q + S G S = 0.
        acl = a - g @ s
        s = _lyapunov(acl, q + s @ g @ s)
    return s


def lqr(a: Array, b: Array, q: Array, r: Array) -> tuple[Array, Array, NDArray[np.complex128]]:
    """K = R^-1 B^T S minimising the integral of x^T Q x + u^T R u; (K, S, eig(A - B K))."""
    a, b, q, r = (np.asarray(x, dtype=float) for x in (a, b, q, r))
    s = solve_care(a, b, q, r)
    k: Array = np.asarray(np.linalg.solve(r, b.T @ s), dtype=np.float64)
    poles: NDArray[np.complex128] = np.asarray(np.linalg.eigvals(a - b @ k), dtype=np.complex128)
    if not np.all(poles.real < 0.0):
        raise RiccatiError("the LQR closed loop is not stable")
    return k, s, poles
