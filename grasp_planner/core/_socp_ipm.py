"""
The compiled primal-dual interior point method behind :class:`~grasp_planner.core.ForceOptimizer`.

:mod:`grasp_planner.core.forces` eliminates the wrench equation once per grasp (the contact
variables are ``x = x_p(w) + N y``: N a null-space basis of the equality rows E, ``x_p = E^+
[w; 0]``, linear in w) and packs the remaining cone program in y::

    minimize    1/2 y'P y + c(w)'y
    subject to  s = h(w) - G y,  s in K = R+^l x Q^q1 x ... x Q^qp

with ``h(w) = h0 - Hw w`` and ``c(w) = c0 + Cw w``. :func:`solve` is one whole re-solve: it
forms h and c, runs the method and maps y back to the contact forces, torsions, object-frame
forces, J and ``||G f - w||``, in one compiled call (numba: nopython, nogil, cached on disk),
since numpy's per-call overhead alone would exceed the solve at these sizes (7 variables and
28 cone rows for 4 hard fingers).

The method is the infeasible-start primal-dual interior point method of CVXOPT's ``coneqp``
(L. Vandenberghe, "The CVXOPT linear and quadratic cone program solvers", 2010): CVXOPT's
starting point, Nesterov-Todd scaling, Mehrotra's predictor-corrector, the Newton systems
reduced to the normal equations ``(P + (W^-1 G)'(W^-1 G)) dy = r`` with a dense Cholesky
factorization and (for the combined step) one step of iterative refinement, step lengths in
the scaled space.

The method runs on the problem for ``w / s``, ``s = max_i |w_i|`` (the bound rows of h scaled
alike, but lowered to a limit when the bound is far above the wrench), and the forces are
scaled back. So every wrench is solved at the same size, ``max_i |w_i / s| = 1``: the
tolerances below (which have a floor of 1) are relative to the wrench at every scale, the
answer for ``a w`` is ``a`` times that for ``w``, and CVXOPT's starting point, whose shift
into the cone is of unit size, is equally good for every wrench (a wrench of a few newtons
solved as it is took about one iteration more). Only a wrench near the float range (``max_i
|w_i| > 1e150``, where squares overflow) is solved as it is, ``s = 1``, as the other solver
paths solve it. On the scaled problem it returns

- ``OPTIMAL`` when the primal and dual residuals are at most the tolerance (relative to their
  largest term, max(1, ||h||, ||G y||, ||s||) and max(1, ||c||, ||P y||, ||G'z||), as
  Clarabel's are) and the duality gap s'z is at most the gap tolerance in absolute or
  relative terms; or, when the method cannot go on, the residuals at most the reduced
  tolerance and the gap at most the gap tolerance; and in both cases only if the forces pass
  the check of the answer (``G f = w``, cones, torsion and bound to the answer tolerance
  relative to ``||w||`` and ``max_i ||f_i||``, as :mod:`grasp_planner.core._answer_check`
  does), and are not near a lowered bound;
- ``INFEASIBLE`` on a Farkas certificate: z in the interior of K (every iterate is), h'z < 0
  and ``||G'z|| <= certificate tolerance * (-h'z)``, which proves that every feasible point
  has a norm of at least 1 / that tolerance (times s); or when ``[w; 0]`` is not in the range
  of E (``||E x_p - [w; 0]|| > consistency tolerance * ||w||``, on the scaled wrench);
- ``UNDECIDED`` otherwise (iteration limit, a singular Newton system, non-finite values, an
  answer that fails the check, a certificate found with a lowered bound): the caller then
  asks Clarabel.

A zero wrench is answered at once by zero forces (the optimum of every objective).
The tolerances come with the packed problem (floats[0:7]: tolerance, reduced tolerance,
certificate, consistency, answer tolerance, bound limit, gap tolerance), so that this file
and the cone operations it calls (:mod:`grasp_planner.core._socp_cones`, whose hash it
records) alone determine numba's cached machine code.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from grasp_planner.core._socp_cones import (
    _apply,
    _cone_violation,
    _factor,
    _factor_solve,
    _into_cone,
    _JIT as _CONES_JIT,
    _jordan,
    _max_step,
    _multiply,
    _multiply_columns,
    _multiply_rows,
    _scale,
    _scaled_transpose,
)
import numba
import numpy as np

#: Statuses of :func:`solve`.
OPTIMAL = 0
INFEASIBLE = 1
UNDECIDED = 2

#: Objective codes in the integer header.
MIN_MAX_FORCE = 0
MIN_SUM_SQUARES = 1
FEASIBILITY = 2

# The packed problem (written by grasp_planner.core.forces._pack). Integer header: these
# sizes, then the second-order cone dimensions, the (k, 3) force and the (k,) torsion indices.
# Floats: the tolerances (_TOLERANCES of them, in the order of the module docstring), then the
# matrices and vectors in the order solve slices them, the contacts' mu and gamma, and the
# normal bound (0 when unbounded).
_M, _N, _VARS, _NW, _K, _NE, _NL, _NSOC, _OBJ, _ITER, _NULL = range(11)
_HEADER = 11
_TOLERANCES = 7
# Wrenches up to this max_i |w_i| are solved at size 1 (module docstring); larger ones, whose
# squares come near overflow, as they are.
_LARGEST_SCALE = 1e150

#: SHA-256 of _socp_cones.py, whose functions numba compiles into the kernel. numba checks a
#: cached kernel against this file only (not against the files of the functions it calls), so
#: the kernel is cached only while _socp_cones.py is the file recorded here; otherwise every
#: process compiles it afresh (correct, about 20 s). Update it with every edit of that file.
CONES_SHA256 = 'b634ff59dd3155207016fce8df28acd68033f89ea371935009d254288e04dec8'


def _cones_recorded() -> bool:
    """Tell whether _socp_cones.py is the file of :data:`CONES_SHA256`."""
    try:
        data = Path(__file__).with_name('_socp_cones.py').read_bytes()
    except OSError:
        return False
    return hashlib.sha256(data).hexdigest() == CONES_SHA256


# The options of _socp_cones (the same fastmath), cached only while its file is the recorded one.
_JIT = dict(_CONES_JIT, cache=_cones_recorded())


# ---------------------------------------------------------------------------------------------
# The interior point method


@numba.njit(**_JIT)
def _interior_point(g, h, c, p, quadratic, constant, nl, off, max_iterations, tolerance,
                    reduced, certificate, gap_tolerance, x, s, z):
    r"""
    Solve the reduced cone program from the starting point (x, s, z), in place.

    Returns (status, iterations). The Newton systems are solved in the scaled space: with
    S = W^-1 G and the scaled residual u = W^-1 (-rz), each direction solves
    (P + S'S) dx = -rx + S'(u - t) for t = lam \ rc, and then
    W^-1 ds = u - S dx and W dz = S dx - u + t.
    """
    m, n = g.shape
    cones = nl + off.shape[0] - 1
    # One allocation for all the work arrays (an allocation costs more than a view).
    buffer = np.empty(2 * n * n + n * m + 3 * n + 11 * m + cones)
    kkt = buffer[:n * n].reshape((n, n))
    normal = buffer[n * n:2 * n * n].reshape((n, n))
    at = 2 * n * n
    scaled = buffer[at:at + n * m].reshape((n, m))
    at += n * m
    rx = buffer[at:at + n]
    dx = buffer[at + n:at + 2 * n]
    work_n = buffer[at + 2 * n:at + 3 * n]
    at += 3 * n
    w = buffer[at:at + m]
    lam = buffer[at + m:at + 2 * m]
    rz = buffer[at + 2 * m:at + 3 * m]
    u = buffer[at + 3 * m:at + 4 * m]
    rc = buffer[at + 4 * m:at + 5 * m]
    t1 = buffer[at + 5 * m:at + 6 * m]
    work_m = buffer[at + 6 * m:at + 7 * m]
    ds = buffer[at + 7 * m:at + 8 * m]
    dz = buffer[at + 8 * m:at + 9 * m]
    ds_scaled = buffer[at + 9 * m:at + 10 * m]
    dz_scaled = buffer[at + 10 * m:at + 11 * m]
    eta = buffer[at + 11 * m:at + 11 * m + cones]

    h_norm = 0.0
    for r in range(m):
        h_norm += h[r] * h[r]
    c_norm = 0.0
    for i in range(n):
        c_norm += c[i] * c[i]

    for iteration in range(max_iterations + 1):
        # Residuals rx = P x + c + G'z, rz = s + G x - h; the gap s'z; the costs. Residuals
        # are relative to the largest of their terms, as Clarabel's are.
        _multiply(g, z, rx, True)
        px = 0.0
        cx = 0.0
        dual = 0.0
        px_norm = 0.0
        gz_norm = 0.0
        for i in range(n):
            t = 0.0
            if quadratic:
                for j in range(n):
                    t += p[i, j] * x[j]
            px += x[i] * t
            px_norm += t * t
            gz_norm += rx[i] * rx[i]
            cx += c[i] * x[i]
            rx[i] += t + c[i]
            dual += rx[i] * rx[i]
        _multiply(g, x, rz, False)
        primal = 0.0
        hz = 0.0
        gap = 0.0
        gx_norm = 0.0
        s_norm = 0.0
        for r in range(m):
            gx_norm += rz[r] * rz[r]
            s_norm += s[r] * s[r]
            rz[r] += s[r] - h[r]
            primal += rz[r] * rz[r]
            hz += h[r] * z[r]
            gap += s[r] * z[r]
        h_scale = np.sqrt(max(1.0, h_norm, gx_norm, s_norm))
        c_scale = np.sqrt(max(1.0, c_norm, px_norm, gz_norm))
        primal = np.sqrt(primal) / h_scale
        dual = np.sqrt(dual) / c_scale
        if not (np.isfinite(primal) and np.isfinite(dual) and np.isfinite(gap)):
            return UNDECIDED, iteration
        cost = max(abs(0.5 * px + cx + constant), abs(-0.5 * px - hz + constant))
        small_gap = gap <= gap_tolerance or gap <= gap_tolerance * cost
        if primal <= tolerance and dual <= tolerance and small_gap:
            return OPTIMAL, iteration
        fallback = UNDECIDED
        if primal <= reduced and dual <= reduced and small_gap:
            fallback = OPTIMAL
        if hz < 0.0:
            # z is inside K: a small G'z relative to -h'z certifies infeasibility.
            if np.sqrt(gz_norm) <= certificate * -hz:
                return INFEASIBLE, iteration
        if iteration == max_iterations:
            return fallback, iteration

        # The normal equations P + S'S: a Gram matrix, positive semidefinite as computed
        # (forming G'W^-2 G directly cancels badly near the optimum).
        _scale(s, z, nl, off, w, eta, lam)
        _scaled_transpose(g, w, eta, nl, off, work_n, scaled)
        for i in range(n):
            for j in range(i + 1):
                t = p[i, j] if quadratic else 0.0
                for r in range(m):
                    t += scaled[i, r] * scaled[j, r]
                normal[i, j] = t
                normal[j, i] = t
        if not _factor(normal, kkt, n):
            return fallback, iteration
        for r in range(m):
            work_m[r] = -rz[r]
        _apply(w, eta, nl, off, work_m, u, True)

        # The predictor (sigma = 0, t = -lam), then the combined step with Mehrotra's sigma
        # and second-order correction.
        mu = gap / cones
        sigma = 0.0
        step = 1.0
        for phase in range(2):
            if phase == 0:
                for r in range(m):
                    t1[r] = -lam[r]
            else:
                _jordan(ds_scaled, dz_scaled, work_m, nl, off, False)
                _jordan(lam, lam, rc, nl, off, False)
                for r in range(m):
                    rc[r] = -rc[r] - work_m[r]
                for i in range(nl):
                    rc[i] += sigma * mu
                for j in range(off.shape[0] - 1):
                    rc[off[j]] += sigma * mu
                _jordan(lam, rc, t1, nl, off, True)
            for r in range(m):
                work_m[r] = u[r] - t1[r]
            _multiply_rows(scaled, work_m, dx)
            for i in range(n):
                dx[i] -= rx[i]
            for i in range(n):
                work_n[i] = dx[i]
            _factor_solve(kkt, dx, n)
            if phase == 1:
                # One step of iterative refinement on the normal equations (the predictor
                # only sets sigma: it goes without).
                for i in range(n):
                    t = work_n[i]
                    for j in range(n):
                        t -= normal[i, j] * dx[j]
                    work_n[i] = t
                _factor_solve(kkt, work_n, n)
                for i in range(n):
                    dx[i] += work_n[i]
            _multiply_columns(scaled, dx, work_m)
            for r in range(m):
                ds_scaled[r] = u[r] - work_m[r]
                dz_scaled[r] = work_m[r] - u[r] + t1[r]
            step = min(_max_step(lam, ds_scaled, nl, off), _max_step(lam, dz_scaled, nl, off))
            if phase == 0:
                sigma = (1.0 - min(1.0, step)) ** 3
        if not np.isfinite(step):
            return fallback, iteration
        step = min(1.0, 0.98 * step)
        _apply(w, eta, nl, off, ds_scaled, ds, False)
        _apply(w, eta, nl, off, dz_scaled, dz, True)
        for i in range(n):
            x[i] += step * dx[i]
        for r in range(m):
            s[r] += step * ds[r]
            z[r] += step * dz[r]
    return UNDECIDED, max_iterations


# An explicit signature: importing this module compiles the kernel (or loads it from the
# cache), and a caller passing other array types gets an error instead of a new compilation.
@numba.njit('UniTuple(int64, 2)(float64[::1], int64[::1], float64[::1], float64[::1])',
            **_JIT)
def solve(floats, ints, wrench, out):
    """
    Solve the packed problem for one wrench; write the results to ``out``.

    ``out`` (10k + 2,) receives the forces (k, 3), object-frame forces (k, 3) and torsions
    (k, 3), torsions (k,), J and ``||G f - w||`` (the three (k, 3) blocks first: one reshape
    gives all of them). Returns (status, iterations).

    The problem is solved for ``w / s``, ``s = max_i |w_i|``, with the bound rows of h scaled
    alike (but lowered to the bound limit, floats[5]), and the forces scaled back: the
    tolerances act relative to the wrench. An answer is OPTIMAL only if it passes the check
    of the forces against the problem (floats[4], as forces._answer_check); a solve with a
    lowered bound that is infeasible or whose forces come near that bound is UNDECIDED.
    """
    m = ints[_M]
    n = ints[_N]
    nvars = ints[_VARS]
    nw = ints[_NW]
    count = ints[_K]
    ne = ints[_NE]
    nl = ints[_NL]
    nsoc = ints[_NSOC]
    nnull = ints[_NULL]
    off = np.empty(nsoc + 1, np.int64)
    off[0] = nl
    for j in range(nsoc):
        off[j + 1] = off[j] + ints[_HEADER + j]
    force_index = ints[_HEADER + nsoc:_HEADER + nsoc + 3 * count]
    torsion_index = ints[_HEADER + nsoc + 3 * count:_HEADER + nsoc + 4 * count]

    at = _TOLERANCES
    g = floats[at:at + m * n].reshape((m, n))
    at += m * n
    h0 = floats[at:at + m]
    at += m
    hw = floats[at:at + m * nw].reshape((m, nw))
    at += m * nw
    p = floats[at:at + n * n].reshape((n, n))
    at += n * n
    c0 = floats[at:at + n]
    at += n
    cw = floats[at:at + n * nw].reshape((n, nw))
    at += n * nw
    constant_map = floats[at:at + nw * nw].reshape((nw, nw))
    at += nw * nw
    start_h = floats[at:at + n + 2 * m]
    at += n + 2 * m
    start_c = floats[at:at + n + 2 * m]
    at += n + 2 * m
    start_map = floats[at:at + (n + 2 * m) * nw].reshape((n + 2 * m, nw))
    at += (n + 2 * m) * nw
    null = floats[at:at + nvars * nnull].reshape((nvars, nnull))
    at += nvars * nnull
    particular = floats[at:at + nvars * nw].reshape((nvars, nw))
    at += nvars * nw
    equality = floats[at:at + ne * nvars].reshape((ne, nvars))
    at += ne * nvars
    outputs = floats[at:at + (6 * count + nw) * (nvars + 1)].reshape((6 * count + nw, nvars + 1))
    at += (6 * count + nw) * (nvars + 1)
    friction = floats[at:at + count]
    at += count
    torsional = floats[at:at + count]
    at += count
    bound = floats[at]

    # The wrench scale, s = max_i |w_i| (every wrench is solved at size 1): a zero wrench is
    # answered by zero forces, the optimum of every J.
    scale = 0.0
    for i in range(nw):
        scale = max(scale, abs(wrench[i]))
    if scale == 0.0:
        for r in range(10 * count + 2):
            out[r] = 0.0
        return OPTIMAL, 0
    if scale > _LARGEST_SCALE:
        # Near the float range (s^2, J of 'min_sum_squares', overflows): solved as it is, as
        # the other solver paths solve it (none of them answers it).
        scale = 1.0
    # One allocation for the work vectors: the scaled wrench, the padded contact variables,
    # h, c, the starting point and the mapped outputs.
    rows = 6 * count + nw
    work = np.empty(nw + nvars + 1 + m + n + n + 2 * m + rows)
    scaled = work[:nw]
    at = nw
    padded = work[at:at + nvars + 1]
    at += nvars + 1
    h = work[at:at + m]
    at += m
    c = work[at:at + n]
    at += n
    point = work[at:at + n + 2 * m]
    at += n + 2 * m
    mapped = work[at:at + rows]
    for i in range(nw):
        scaled[i] = wrench[i] / scale
    # h0 is the bound in the bound rows and 0 elsewhere: scaled by 1 / s, or lowered.
    factor = 1.0 / scale
    lowered = False
    if bound > 0.0 and bound / scale > floats[5]:
        factor = floats[5] / bound
        lowered = True

    # The particular solution and the consistency of the wrench equation.
    padded[nvars] = 0.0
    for v in range(nvars):
        t = 0.0
        for i in range(nw):
            t += particular[v, i] * scaled[i]
        padded[v] = t
    wrench_norm = 0.0
    for i in range(nw):
        wrench_norm += scaled[i] * scaled[i]
    inconsistency = 0.0
    for e in range(ne):
        t = -scaled[e] if e < nw else 0.0
        for v in range(nvars):
            t += equality[e, v] * padded[v]
        inconsistency += t * t
    status = OPTIMAL
    iterations = 0
    if np.sqrt(inconsistency) > floats[3] * max(1.0, np.sqrt(wrench_norm)):
        return INFEASIBLE, 0
    for r in range(m):
        h[r] = h0[r] * factor
        for i in range(nw):
            h[r] -= hw[r, i] * scaled[i]
    if n == 0:
        # The wrench equation fixes the forces: x_p is the only candidate, feasible when
        # h = h0 - Hw w is in K (to the reduced tolerance), clearly infeasible when it is
        # further out than 100 times that (a cone row separates it), else left to Clarabel.
        size = 0.0
        for r in range(m):
            size += h[r] * h[r]
        size = max(1.0, np.sqrt(size))
        violation = _cone_violation(h, nl, off) / size
        if violation > 100.0 * floats[1]:
            status = INFEASIBLE
        elif violation > floats[1]:
            status = UNDECIDED
    else:
        for j in range(n):
            c[j] = c0[j]
            for i in range(nw):
                c[j] += cw[j, i] * scaled[i]
        for r in range(n + 2 * m):
            t = factor * start_h[r] + start_c[r]
            for i in range(nw):
                t += start_map[r, i] * scaled[i]
            point[r] = t
        x = point[:n]
        s = point[n:n + m]
        z = point[n + m:]
        _into_cone(s, nl, off)
        _into_cone(z, nl, off)
        constant = 0.0
        for i in range(nw):
            for j in range(nw):
                constant += scaled[i] * constant_map[i, j] * scaled[j]
        status, iterations = _interior_point(g, h, c, p, ints[_OBJ] == MIN_SUM_SQUARES,
                                             constant, nl, off, ints[_ITER], floats[0], floats[1],
                                             floats[2], floats[6], x, s, z)
        for v in range(nvars):
            t = 0.0
            for i in range(nnull):
                t += null[v, i] * x[i]
            padded[v] += t
    if lowered and status == INFEASIBLE:
        return UNDECIDED, iterations
    if status != OPTIMAL:
        return status, iterations

    # The check of the answer, in units of the scale (padded is still scaled).
    largest = 0.0
    squares = 0.0
    for i in range(count):
        norm = 0.0
        for j in range(3):
            f = padded[force_index[3 * i + j]]
            norm += f * f
        largest = max(largest, norm)
        squares += norm
    largest = np.sqrt(largest)
    size = np.sqrt(wrench_norm)
    violation = 0.0
    peak = 0.0
    for i in range(count):
        fx = padded[force_index[3 * i]]
        fy = padded[force_index[3 * i + 1]]
        fz = padded[force_index[3 * i + 2]]
        peak = max(peak, fz)
        violation = max(violation, (np.sqrt(fx * fx + fy * fy) - friction[i] * fz) /
                        max(largest, 1e-300), -fz / max(largest, 1e-300),
                        (abs(padded[torsion_index[i]]) - torsional[i] * fz) /
                        (torsional[i] * largest + size))
    if bound > 0.0:
        violation = max(violation, peak * scale / bound - 1.0)
    if lowered and peak > 0.5 * floats[5]:
        return UNDECIDED, iterations

    for r in range(rows):
        t = 0.0
        for v in range(nvars + 1):
            t += outputs[r, v] * padded[v]
        mapped[r] = t
    for i in range(count):
        for j in range(3):
            out[3 * i + j] = padded[force_index[3 * i + j]] * scale
        out[9 * count + i] = padded[torsion_index[i]] * scale
    for r in range(6 * count):
        out[3 * count + r] = mapped[r] * scale
    residual = 0.0
    for i in range(nw):
        t = mapped[6 * count + i] - scaled[i]
        residual += t * t
    residual = np.sqrt(residual)
    violation = max(violation, residual / size)
    objective = ints[_OBJ]
    if objective == MIN_MAX_FORCE:
        out[10 * count] = largest * scale
    elif objective == MIN_SUM_SQUARES:
        out[10 * count] = squares * scale * scale
    else:
        out[10 * count] = 0.0
    out[10 * count + 1] = residual * scale
    if not violation <= floats[4]:
        return UNDECIDED, iterations
    for r in range(10 * count + 2):
        if not np.isfinite(out[r]):
            return UNDECIDED, iterations
    return OPTIMAL, iterations
