"""Continuous-time LQR in plain Python: the algebraic Riccati equation solved once.

``lqr(A, B, Q, R)`` returns the gain K and the Riccati solution S that
``control.lqr`` returns for a stabilisable, detectable system, so that the agent
imports neither python-control and scipy (about 100 MB of RSS per agent
process) nor numpy (15 MB more, measured here: 10.8 MB for a bare interpreter,
26.0 MB after ``import numpy``).  tests/test_lqr.py pins it to ``control.lqr``.
Matrices are sequences of rows (lists, tuples or numpy arrays in; lists out).

The method: the matrix sign function W of the Hamiltonian
H = [[A, -B R^-1 B^T], [-Q, -A^T]] by Newton's iteration with determinant
scaling (Roberts 1980); the stable invariant subspace is the null space of
W + I, which gives S by least squares; then Newton-Kleinman steps, each a
Lyapunov equation solved by vectorisation (the systems here have a handful of
states). Independent subsystems are solved apart: the position loop's 9 states
are three axes of 3 (9 unknowns per Lyapunov step instead of 81), which takes an
agent's start-up design from about 37 ms to 10 ms on a slow machine.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Matrix = list[list[float]]
MatrixLike = Sequence[Sequence[float]]


class RiccatiError(ValueError):
    """The Riccati equation has no stabilising solution for these matrices."""


def _matrix(x: MatrixLike) -> Matrix:
    return [[float(v) for v in row] for row in x]


def _shape(x: Matrix) -> tuple[int, int]:
    return len(x), (len(x[0]) if x else 0)


def _eye(n: int) -> Matrix:
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def _t(a: Matrix) -> Matrix:
    return [list(col) for col in zip(*a, strict=True)]


def _mul(a: Matrix, b: Matrix) -> Matrix:
    bt = _t(b)
    return [[sum(x * y for x, y in zip(row, col, strict=True)) for col in bt] for row in a]


def _add(a: Matrix, b: Matrix, scale: float = 1.0) -> Matrix:
    """a + scale b."""
    return [[x + scale * y for x, y in zip(ra, rb, strict=True)] for ra, rb in zip(a, b, strict=True)]


def _sym(a: Matrix) -> Matrix:
    n = len(a)
    return [[0.5 * (a[i][j] + a[j][i]) for j in range(n)] for i in range(n)]


def _norm1(a: Matrix) -> float:
    return max((sum(abs(row[j]) for row in a) for j in range(len(a[0]))), default=0.0)


def _solve(a: Matrix, b: Matrix) -> tuple[Matrix, float]:
    """X with A X = B (Gauss-Jordan, partial pivoting), and log |det A|.

    Raises ZeroDivisionError if A is singular to working precision.
    """
    n = len(a)
    m = len(b[0])
    aug = [list(ra) + list(rb) for ra, rb in zip(a, b, strict=True)]
    scale = max((abs(v) for row in a for v in row), default=0.0)
    tiny = 1e-14 * scale
    log_det = 0.0
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(aug[r][col]))
        p = aug[piv][col]
        if abs(p) <= tiny:
            raise ZeroDivisionError("singular matrix")
        if piv != col:
            aug[col], aug[piv] = aug[piv], aug[col]
        log_det += math.log(abs(p))
        inv_p = 1.0 / p
        row = [v * inv_p for v in aug[col]]
        aug[col] = row
        for r in range(n):
            if r != col:
                f = aug[r][col]
                if f != 0.0:
                    ar = aug[r]
                    aug[r] = [x - f * y for x, y in zip(ar, row, strict=True)]
    return [r[n : n + m] for r in aug], log_det


def _check(a: Matrix, b: Matrix, q: Matrix, r: Matrix) -> None:
    n, m = _shape(b)
    if _shape(a) != (n, n):
        raise ValueError(f"A must be square with as many rows as B ({n}), got shape {_shape(a)}")
    if _shape(q) != (n, n):
        raise ValueError(f"Q must be {n}x{n}, got shape {_shape(q)}")
    if _shape(r) != (m, m):
        raise ValueError(f"R must be {m}x{m}, got shape {_shape(r)}")


def _lyapunov(a: Matrix, c: Matrix) -> Matrix:
    """X with A^T X + X A + C = 0, by vectorisation (n^2 unknowns, column-major vec)."""
    n = len(a)
    size = n * n
    op = [[0.0] * size for _ in range(size)]
    for j in range(n):
        for i in range(n):
            row = op[j * n + i]
            # (A^T X)_ij = sum_k A_ki X_kj and (X A)_ij = sum_k X_ik A_kj
            for k in range(n):
                row[j * n + k] += a[k][i]
                row[k * n + i] += a[k][j]
    rhs = [[-c[i][j]] for j in range(n) for i in range(n)]
    try:
        x, _ = _solve(op, rhs)
    except ZeroDivisionError:
        raise RiccatiError("the Newton-Kleinman step's closed loop has eigenvalues on the axis") from None
    return _sym([[x[j * n + i][0] for j in range(n)] for i in range(n)])


def _sign(h: Matrix) -> Matrix:
    """The matrix sign function of h by the scaled Newton iteration."""
    size = len(h)
    z = h
    for _ in range(100):
        try:
            zi, log_det = _solve(z, _eye(size))
        except ZeroDivisionError:
            break
        c = math.exp(-log_det / size)
        nxt = [
            [0.5 * (c * x + y / c) for x, y in zip(rz, ri, strict=True)] for rz, ri in zip(z, zi, strict=True)
        ]
        done = _norm1(_add(nxt, z, -1.0)) <= 1e-12 * _norm1(nxt)
        z = nxt
        if done:
            return z
    raise RiccatiError(
        "the Hamiltonian has eigenvalues on the imaginary axis: the system is not "
        "stabilisable or detectable with these weights"
    )


def _subsystems(a: Matrix, b: Matrix, q: Matrix, r: Matrix) -> list[tuple[list[int], list[int]]] | None:
    """The independent subproblems, as (states, inputs) index lists: the groups of states
    and inputs that no nonzero entry of A, B, Q or R couples across groups.  None when
    there is only one, or a group has states and no input (solved whole, where a mode
    no input reaches is refused)."""
    n, m = len(a), len(r)
    group = list(range(n + m))  # union-find over the states 0..n-1 and the inputs n..n+m-1

    def root(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    def join(i: int, j: int) -> None:
        group[root(i)] = root(j)

    for i in range(n):
        for j in range(n):
            if a[i][j] != 0.0 or q[i][j] != 0.0:
                join(i, j)
        for k in range(m):
            if b[i][k] != 0.0:
                join(i, n + k)
    for k in range(m):
        for j in range(m):
            if r[k][j] != 0.0:
                join(n + k, n + j)
    parts: dict[int, tuple[list[int], list[int]]] = {}
    for v in range(n + m):
        states, inputs = parts.setdefault(root(v), ([], []))
        (states if v < n else inputs).append(v if v < n else v - n)
    with_states = [p for p in parts.values() if p[0]]
    if len(with_states) < 2 or any(not inputs for _, inputs in with_states):
        return None
    return with_states


def solve_care(a: MatrixLike, b: MatrixLike, q: MatrixLike, r: MatrixLike, *, refine: int = 2) -> Matrix:
    """The stabilising solution S of A^T S + S A - S B R^-1 B^T S + Q = 0.

    A system made of independent subsystems (the position loop's three axes) is
    solved one subsystem at a time, S block by block: the same S, in a
    thousandth of the arithmetic (each Lyapunov step has n^2 unknowns).  Inputs
    that drive no state have no block: their rows of K are zero."""
    am, bm, qm, rm = _matrix(a), _matrix(b), _matrix(q), _matrix(r)
    _check(am, bm, qm, rm)
    parts = _subsystems(am, bm, qm, rm)
    if parts is None:
        return _solve_care(am, bm, qm, rm, refine)
    n = len(am)
    s = [[0.0] * n for _ in range(n)]
    for states, inputs in parts:
        sub = _solve_care(
            [[am[i][j] for j in states] for i in states],
            [[bm[i][k] for k in inputs] for i in states],
            [[qm[i][j] for j in states] for i in states],
            [[rm[k][j] for j in inputs] for k in inputs],
            refine,
        )
        for x, i in enumerate(states):
            for y, j in enumerate(states):
                s[i][j] = sub[x][y]
    return s


def _solve_care(am: Matrix, bm: Matrix, qm: Matrix, rm: Matrix, refine: int) -> Matrix:
    n = len(am)
    try:
        r_inv_bt, _ = _solve(rm, _t(bm))
    except ZeroDivisionError:
        raise ValueError("R must be invertible") from None
    g = _mul(bm, r_inv_bt)
    h = [am[i] + [-v for v in g[i]] for i in range(n)] + [
        [-v for v in qm[i]] + [-am[j][i] for j in range(n)] for i in range(n)
    ]
    w = _sign(h)
    # Eigenvalues of H pair as (l, -l): as many stable as unstable, trace(sign) = 0.
    if abs(sum(w[i][i] for i in range(2 * n))) > 0.5:
        raise RiccatiError(
            "the Hamiltonian's stable subspace has the wrong dimension: the system is not "
            "stabilisable or detectable with these weights"
        )
    # The stable subspace [I; S] is the null space of W + I:
    # [W12; W22 + I] S = -[W11 + I; W21], solved by least squares.
    lhs = [w[i][n:] for i in range(n)] + [[w[n + i][n + j] + (i == j) for j in range(n)] for i in range(n)]
    rhs = [[-(w[i][j] + (i == j)) for j in range(n)] for i in range(n)] + [
        [-w[n + i][j] for j in range(n)] for i in range(n)
    ]
    lt = _t(lhs)
    try:
        s, _ = _solve(_mul(lt, lhs), _mul(lt, rhs))
    except ZeroDivisionError:
        raise RiccatiError(
            "the stable subspace of the Hamiltonian is degenerate: the system is not "
            "stabilisable or detectable with these weights"
        ) from None
    s = _sym(s)
    for _ in range(refine):
        # Newton-Kleinman: S_next solves (A - G S)^T S_next + S_next (A - G S) + Q + S G S = 0.
        acl = _add(am, _mul(g, s), -1.0)
        s = _lyapunov(acl, _add(qm, _mul(_mul(s, g), s)))
    return s


def lqr(a: MatrixLike, b: MatrixLike, q: MatrixLike, r: MatrixLike) -> tuple[Matrix, Matrix]:
    """K = R^-1 B^T S minimising the integral of x^T Q x + u^T R u, and S."""
    s = solve_care(a, b, q, r)
    bm, rm = _matrix(b), _matrix(r)
    k, _ = _solve(rm, _mul(_t(bm), s))
    return k, s
