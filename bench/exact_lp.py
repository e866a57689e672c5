"""
The closure LP of ``evaluate_wrenches`` solved in exact rational arithmetic: ground truth.

The LP is that of :func:`grasp_planner.core.quality._closure_margin` on the normalized
wrenches ``unit`` (N, n) and their float mean, the data HiGHS receives:
``max t  s.t.  mean t + W^T s = 0,  t + sum s = 1,  t, s >= 0``. Every float is converted to a
:class:`fractions.Fraction` exactly and a two-phase tableau simplex with Bland's rule (which
cannot cycle) runs on them, so the optimum returned is the LP's own, with no rounding and no
tolerance. About 0.1 s for N = 24, n = 6: for samples, not batches.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Optional

import numpy as np

Row = list[Fraction]


def _pivot(table: list[Row], basis: list[int], row: int, column: int) -> None:
    value = table[row][column]
    table[row] = [entry / value for entry in table[row]]
    for i, other in enumerate(table):
        factor = other[column]
        if i != row and factor != 0:
            table[i] = [a - factor * b for a, b in zip(other, table[row])]
    basis[row] = column


def _minimize(table: list[Row], basis: list[int], cost: Row, columns: int) -> None:
    """Bland's rule over the first ``columns`` columns until no reduced cost is negative."""
    while True:
        entering = -1
        for j in range(columns):
            if j in basis:
                continue
            reduced = cost[j] - sum(cost[b] * row[j] for b, row in zip(basis, table))
            if reduced < 0:
                entering = j
                break
        if entering < 0:
            return
        leaving, best = -1, Fraction(0)
        for i, row in enumerate(table):
            if row[entering] > 0:
                ratio = row[-1] / row[entering]
                if leaving < 0 or ratio < best or (ratio == best
                                                   and basis[i] < basis[leaving]):
                    leaving, best = i, ratio
        if leaving < 0:
            raise ArithmeticError('unbounded closure LP')   # t + sum s = 1 bounds it
        _pivot(table, basis, leaving, entering)


def exact_margin(unit: np.ndarray, mean: Optional[np.ndarray] = None) -> Fraction:
    """
    Return the exact optimum t* of the closure LP (0 when it is infeasible).

    Parameters
    ----------
    unit : (N, n) float
        Normalized wrenches (largest norm 1).
    mean : (n,) float, optional
        The mean column as the LP receives it; ``unit.mean(axis=0)`` when omitted.

    """
    points = np.asarray(unit, dtype=np.float64)
    size, dim = points.shape
    centre = points.mean(axis=0) if mean is None else np.asarray(mean, dtype=np.float64)
    rows, variables = dim + 1, size + 1
    table: list[Row] = []
    for d in range(dim):
        coefficients = [Fraction(float(centre[d]))] + [Fraction(float(v)) for v in points[:, d]]
        table.append(coefficients + [Fraction(int(i == d)) for i in range(rows)]
                     + [Fraction(0)])
    table.append([Fraction(1)] * variables + [Fraction(int(i == dim)) for i in range(rows)]
                 + [Fraction(1)])
    basis = list(range(variables, variables + rows))
    _minimize(table, basis, [Fraction(0)] * variables + [Fraction(1)] * rows, variables + rows)
    if any(b >= variables and table[i][-1] > 0 for i, b in enumerate(basis)):
        return Fraction(0)
    for i in range(rows):
        if basis[i] >= variables:
            column = next((j for j in range(variables)
                           if table[i][j] != 0 and j not in basis), -1)
            if column >= 0:
                _pivot(table, basis, i, column)
    # A redundant row keeps its artificial basic at level 0, which phase 2 cannot move.
    cost = [Fraction(-1)] + [Fraction(0)] * (variables + rows - 1)
    _minimize(table, basis, cost, variables)
    return next((table[i][-1] for i, b in enumerate(basis) if b == 0), Fraction(0))
