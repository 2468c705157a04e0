"""One OSQP workspace kept across control ticks: set up once, then update and warm-start.

``qpsolvers.solve_problem(..., solver="osqp")`` builds a new OSQP workspace (matrix copies,
the KKT factorisation) at every call. The redundancy QP of a control tick has the same size and
the same sparsity pattern from one tick to the next, only the numbers change, which is the case
OSQP's ``update`` is made for: new values of ``P``, ``A``, ``q``, ``l``, ``u``, one numerical
refactorisation, and the ADMM iterations start from the previous tick's solution.

The patterns are declared dense (every entry a structural non-zero, zeros included), so any
matrix of the same shape fits them. A change of shape or of which constraint blocks are present
(equalities, general inequalities, box bounds) sets the workspace up again.

The QP, in qpsolvers' names (``P`` symmetric)::

    min 1/2 x^T P x + q^T x   s.t.   A x = b,   G x <= h,   lb <= x <= ub

is passed to OSQP as ``l <= C x <= u`` with ``C = [A; G; I]`` and ``(l, u) = ([b; -inf; lb],
[b; h; ub])``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

__all__ = ["PersistentOSQP"]


def _dense_csc(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (indices, indptr) of a fully populated rows x cols CSC matrix."""
    indices = np.tile(np.arange(rows, dtype=np.int64), cols)
    indptr = np.arange(cols + 1, dtype=np.int64) * rows
    return indices, indptr


def _upper_csc(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(row, col) of the upper triangle in CSC order, and its (indices, indptr)."""
    cols = np.repeat(np.arange(n), np.arange(1, n + 1))
    rows = np.concatenate([np.arange(j + 1) for j in range(n)])
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int64)
    return rows, cols, rows.astype(np.int64), indptr


class PersistentOSQP:
    """Solve a sequence of same-shaped QPs with one OSQP workspace (update + warm start).

    ``settings`` go to ``OSQP.setup`` (``raise_error`` is handled here: a failure is returned,
    never raised). :meth:`solve` returns ``(x, reason)``: the solution and ``None``, or ``None``
    and OSQP's status text. ``setups`` counts how often the workspace was (re)built.
    """

    def __init__(self, settings: dict[str, Any] | None = None) -> None:
        opts = dict(settings or {})
        opts.pop("raise_error", None)
        self.settings = opts
        self.setups = 0
        self._solver: Any = None
        self._key: tuple[int, int, int, bool] | None = None
        self._p_rows = self._p_cols = np.empty(0, dtype=np.int64)
        self._c: np.ndarray | None = None  # the stacked constraint matrix, reused

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        A: np.ndarray | None = None,
        b: np.ndarray | None = None,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
    ) -> tuple[np.ndarray | None, str | None]:
        import osqp

        n = q.shape[0]
        m_eq = 0 if A is None else A.shape[0]
        m_in = 0 if G is None else G.shape[0]
        box = lb is not None or ub is not None
        key = (n, m_eq, m_in, box)
        rows = m_eq + m_in + (n if box else 0)
        if self._c is None or self._c.shape != (rows, n):
            self._c = np.zeros((rows, n))
        C = self._c
        lo = np.empty(rows)
        hi = np.empty(rows)
        r = 0
        if A is not None and b is not None:
            C[:m_eq] = A
            lo[:m_eq] = b
            hi[:m_eq] = b
            r = m_eq
        if G is not None and h is not None:
            C[r : r + m_in] = G
            lo[r : r + m_in] = -np.inf
            hi[r : r + m_in] = h
            r += m_in
        if box:
            C[r:] = 0.0
            C[r:].flat[:: n + 1] = 1.0
            lo[r:] = -np.inf if lb is None else lb
            hi[r:] = np.inf if ub is None else ub
        Px = P[self._p_rows, self._p_cols] if key == self._key else None
        Cx = C.ravel(order="F")
        if key != self._key:
            p_rows, p_cols, p_ind, p_ptr = _upper_csc(n)
            self._p_rows, self._p_cols = p_rows, p_cols
            P_csc = sp.csc_matrix((P[p_rows, p_cols], p_ind, p_ptr), shape=(n, n))
            c_ind, c_ptr = _dense_csc(rows, n)
            C_csc = sp.csc_matrix((Cx.copy(), c_ind, c_ptr), shape=(rows, n))
            self._solver = osqp.OSQP()
            self._solver.setup(P_csc, q, C_csc, lo, hi, **self.settings)
            self._key = key
            self.setups += 1
        else:
            if rows:
                self._solver.update(Px=Px, Ax=Cx, q=q, l=lo, u=hi)
            else:  # no constraints at all: OSQP has an empty A, nothing to update there
                self._solver.update(Px=Px, q=q)
        res = self._solver.solve(raise_error=False)
        status = str(getattr(res.info, "status", "unknown"))
        if status != "solved" or res.x is None:  # as qpsolvers: only OSQP_SOLVED is found
            self._key = None  # start afresh next time: no warm start from a failed solve
            return None, f"status {status}"
        return np.array(res.x, dtype=float), None
