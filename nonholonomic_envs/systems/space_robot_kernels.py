"""Compiled row kernels of the space robot at the torque level (section 7.7), for numba.

`SpaceRobotDynamic.flow` (RK4 with `substeps` substeps of the reduced model) and
`SpaceRobotDynamic.computed_torque` (7.42) evaluate, per state, a handful of n x n matrices;
as batched numpy code that is ~50 whole-array calls per right-hand side, twenty right-hand
sides per control period, and on the leaderboard's batches (tens of rows) the per-call
overhead, not the arithmetic, is the cost. These kernels do the same mathematics row by row
in one compiled loop. This module imports numba at import time: it is imported lazily by
`space_robot_dynamics`, which keeps the numpy path when numba is missing.

The right-hand side, per row, with the chapter's notation (section 7.7, (7.31)-(7.33)):

* relative angles theta_i - theta_j = phi_j + ... + phi_{i-1} (i > j; theta_1 is cyclic and
  never enters), c_ij, s_ij their cosine and sine;
* B_ij = H_ij c_ij, B_ii = H_ii + J_i (7.31);
* theta_1dot = s(phi) . v with s_k = -(sum_{j > k} w_j) / (sum_j w_j), w_j = sum_i B_ij
  (7.33), and thetadot = (theta_1dot, theta_1dot + v_1, ...);
* n_k = sum_h H_kh sin(theta_k - theta_h) thetadot_h^2 (the velocity terms);
* thetaddot = B^{-1} (P^T tau - n) by an LDL^T factorization of B (symmetric positive
  definite, so no pivoting is needed), and vdot = P thetaddot.

The same formulas as the numpy kernels (`SpaceRobotDynamics.xdot`, whose solve is LAPACK's),
so the results agree to rounding, not bitwise; tests/systems/test_space_robot_dynamics.py checks them
against `xdot`/np.linalg.solve, the sympy reduced model and solve_ivp. No branch tests for
finiteness: a NaN/inf state or torque propagates to a non-finite result, which the env turns
into a numerical fault as before.

Layout: `flow_rows` and `computed_torque_rows` work for any n (D, the diagonal of B, is passed
as a tuple, so n is a compile-time constant and the small loops are specialized per n);
`flow_rows3` is the three-body flow (every default env) written out on scalars. numba keeps
the machine code in its on-disk cache next to this file: the first use after a change of
this file compiles (seconds), later processes load it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from nonholonomic_envs.jit import INLINE_OPTIONS, KERNEL_OPTIONS

__all__ = ["flow_rows", "flow_rows3", "computed_torque_rows"]


@numba.njit(**INLINE_OPTIONS)
def _inertia(phi, H, D, B, S):  # pragma: no cover - compiled
    """B(phi) (7.31) into B, S_ij = sin(theta_i - theta_j) into S (both n x n)."""
    n = len(D)
    for i in range(n):
        B[i, i] = D[i]
        S[i, i] = 0.0
        a = 0.0
        for j in range(i - 1, -1, -1):
            a = phi[j] if j == i - 1 else a + phi[j]  # theta_i - theta_j
            c = math.cos(a)
            s = math.sin(a)
            B[i, j] = H[i, j] * c
            B[j, i] = B[i, j]
            S[i, j] = s
            S[j, i] = -s


@numba.njit(**INLINE_OPTIONS)
def _theta1dot(B, v, D):  # pragma: no cover - compiled
    """theta_1dot = s(phi) . v (7.33) from the column sums w_j of B and their tail sums."""
    n = len(D)
    tail = 0.0
    num = 0.0
    for j in range(n - 1, 0, -1):
        w = 0.0
        for i in range(n):
            w += B[i, j]
        tail += w
        num += tail * v[j - 1]
    w0 = 0.0
    for i in range(n):
        w0 += B[i, 0]
    return -num / (tail + w0)


@numba.njit(**INLINE_OPTIONS)
def _velocity_terms(th1, v, H, S, td, nv, D):  # pragma: no cover - compiled
    """n_k = sum_h H_kh sin(theta_k - theta_h) thetadot_h^2 into nv; thetadot into td."""
    n = len(D)
    td[0] = th1
    for k in range(1, n):
        td[k] = td[k - 1] + v[k - 1]
    for k in range(n):
        acc = 0.0
        for h in range(n):
            if h != k:
                acc += H[k, h] * S[k, h] * (td[h] * td[h])
        nv[k] = acc


@numba.njit(**INLINE_OPTIONS)
def _ldl(B, L, d, n):  # pragma: no cover - compiled
    """B = L diag(d) L^T (L unit lower triangular) for symmetric positive definite B (n x n)."""
    for j in range(n):
        acc = B[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k] * d[k]
        d[j] = acc
        L[j, j] = 1.0
        for i in range(j + 1, n):
            acc = B[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k] * d[k]
            L[i, j] = acc / d[j]


@numba.njit(**INLINE_OPTIONS)
def _ldl_solve(L, d, r, y, n):  # pragma: no cover - compiled
    """y = (L diag(d) L^T)^{-1} r (y may be r)."""
    for i in range(n):
        acc = r[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc
    for i in range(n - 1, -1, -1):
        acc = y[i] / d[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * y[k]
        y[i] = acc


@numba.njit(**INLINE_OPTIONS)
def _rhs(phi, v, pt, H, D, P, B, S, L, d, td, nv, vdot):  # pragma: no cover - compiled
    """(theta_1dot, vdot) of the reduced model at (phi, v) under the torques with P^T tau = pt."""
    n = len(D)
    _inertia(phi, H, D, B, S)
    th1 = _theta1dot(B, v, D)
    _velocity_terms(th1, v, H, S, td, nv, D)
    for k in range(n):
        nv[k] = pt[k] - nv[k]
    _ldl(B, L, d, n)
    _ldl_solve(L, d, nv, nv, n)  # thetaddot
    for k in range(n - 1):
        acc = 0.0
        for i in range(n):
            acc += P[k, i] * nv[i]
        vdot[k] = acc
    return th1


@numba.njit(**INLINE_OPTIONS)
def _rhs_workspace(n):  # pragma: no cover - compiled
    """The right-hand side's work arrays for n bodies: B, S, L (n x n) and d, td, nv (n)."""
    return np.empty((n, n)), np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty(n), np.empty(n)


@numba.njit(**INLINE_OPTIONS)
def _load_row(x, r, n, phi, v):  # pragma: no cover - compiled
    """phi, v <- the joint angles and velocities of state row x[r] = (theta_1, phi, v)."""
    for k in range(n - 1):
        phi[k] = x[r, 1 + k]
        v[k] = x[r, n + k]


@numba.njit(**KERNEL_OPTIONS)
def flow_rows(x, tau, dt, substeps, H, D, P, out):  # pragma: no cover - compiled
    """RK4 (`integrators.rk4_step`'s stages and update) of the reduced model, row by row.

    x: (N, 2n-1) states (theta_1, phi, v); tau: (N, n-1) constant torques; out: (N, 2n-1).
    Only (phi, v) enter the right-hand side; theta_1 is integrated from its rates. D is a
    tuple (its length n is a compile-time constant: the small loops are unrolled per n)."""
    n = len(D)
    m = n - 1
    h = dt / substeps
    ha = 0.5 * h
    c6 = h / 6.0
    B, S, L, d, td, nv = _rhs_workspace(n)
    pt = np.empty(n)
    phi = np.empty(m)
    v = np.empty(m)
    ps = np.empty(m)
    # stage rates: the phi rates of a stage are its velocities (v, v2, v3, v4), the v rates kv*
    v2 = np.empty(m)
    v3 = np.empty(m)
    v4 = np.empty(m)
    kv1 = np.empty(m)
    kv2 = np.empty(m)
    kv3 = np.empty(m)
    kv4 = np.empty(m)
    for r in range(x.shape[0]):
        for k in range(n):
            acc = 0.0
            for j in range(m):
                acc += P[j, k] * tau[r, j]
            pt[k] = acc
        th = x[r, 0]
        _load_row(x, r, n, phi, v)
        for _ in range(substeps):
            k1 = _rhs(phi, v, pt, H, D, P, B, S, L, d, td, nv, kv1)
            for k in range(m):
                ps[k] = phi[k] + ha * v[k]
                v2[k] = v[k] + ha * kv1[k]
            k2 = _rhs(ps, v2, pt, H, D, P, B, S, L, d, td, nv, kv2)
            for k in range(m):
                ps[k] = phi[k] + ha * v2[k]
                v3[k] = v[k] + ha * kv2[k]
            k3 = _rhs(ps, v3, pt, H, D, P, B, S, L, d, td, nv, kv3)
            for k in range(m):
                ps[k] = phi[k] + h * v3[k]
                v4[k] = v[k] + h * kv3[k]
            k4 = _rhs(ps, v4, pt, H, D, P, B, S, L, d, td, nv, kv4)
            th = th + c6 * (((k1 + 2.0 * k2) + 2.0 * k3) + k4)
            for k in range(m):
                phi[k] = phi[k] + c6 * (((v[k] + 2.0 * v2[k]) + 2.0 * v3[k]) + v4[k])
                v[k] = v[k] + c6 * (((kv1[k] + 2.0 * kv2[k]) + 2.0 * kv3[k]) + kv4[k])
        out[r, 0] = th
        for k in range(m):
            out[r, 1 + k] = phi[k]
            out[r, n + k] = v[k]


@numba.njit(**INLINE_OPTIONS)
def _rhs3(p1, p2, v1, v2, pt0, pt1, pt2, h10, h20, h21, d0, d1, d2):  # pragma: no cover - compiled
    """`_rhs` written out for n = 3 on scalars: (theta_1dot, vdot_1, vdot_2).

    The same formulas as the general kernel (B of (7.31) with b_ij = H_ij c_ij, s(phi) of
    (7.33), the velocity terms n, the LDL^T solve of B thetaddot = P^T tau - n and vdot =
    P thetaddot) with every intermediate a local scalar, which the compiler keeps in
    registers (the general kernel goes through small n x n work arrays). theta_i - theta_j:
    theta_2 - theta_1 = phi_1, theta_3 - theta_2 = phi_2, theta_3 - theta_1 = phi_1 + phi_2."""
    c10 = math.cos(p1)
    s10 = math.sin(p1)
    c21 = math.cos(p2)
    s21 = math.sin(p2)
    a20 = p1 + p2
    c20 = math.cos(a20)
    s20 = math.sin(a20)
    b10 = h10 * c10
    b20 = h20 * c20
    b21 = h21 * c21
    # column sums w_j of B and their tails T_i = sum_{j >= i} w_j; theta_1dot = s . v
    t2 = b20 + b21 + d2
    t1 = t2 + (b10 + d1 + b21)
    t0 = t1 + (d0 + b10 + b20)
    th1 = -(t1 * v1 + t2 * v2) / t0
    # thetadot and its squares; n_k = sum_h H_kh sin(theta_k - theta_h) thetadot_h^2
    td1 = th1 + v1
    td2 = td1 + v2
    q0 = th1 * th1
    q1 = td1 * td1
    q2 = td2 * td2
    hs10 = h10 * s10
    hs20 = h20 * s20
    hs21 = h21 * s21
    r0 = pt0 + (hs10 * q1 + hs20 * q2)
    r1 = pt1 - (hs10 * q0 - hs21 * q2)
    r2 = pt2 - (hs20 * q0 + hs21 * q1)
    # B = L diag(e) L^T, then thetaddot = B^{-1} r
    l10 = b10 / d0
    l20 = b20 / d0
    e1 = d1 - l10 * l10 * d0
    l21 = (b21 - l20 * l10 * d0) / e1
    e2 = d2 - l20 * l20 * d0 - l21 * l21 * e1
    z1 = r1 - l10 * r0
    z2 = r2 - l20 * r0 - l21 * z1
    y2 = z2 / e2
    y1 = z1 / e1 - l21 * y2
    y0 = r0 / d0 - l10 * y1 - l20 * y2
    return th1, y1 - y0, y2 - y1


@numba.njit(**KERNEL_OPTIONS)
def flow_rows3(x, tau, dt, substeps, H, D, P, out):  # pragma: no cover - compiled
    """`flow_rows` for n = 3 (the chapter's robot, every SpaceRobotDynamic-v0 default) with
    `_rhs3`; the same RK4 stages and update. P must be the chain's P (7.32): P^T tau =
    (-tau_1, tau_1 - tau_2, tau_2)."""
    h = dt / substeps
    ha = 0.5 * h
    c6 = h / 6.0
    h10 = H[1, 0]
    h20 = H[2, 0]
    h21 = H[2, 1]
    d0, d1, d2 = D
    for r in range(x.shape[0]):
        pt0 = P[0, 0] * tau[r, 0] + P[1, 0] * tau[r, 1]
        pt1 = P[0, 1] * tau[r, 0] + P[1, 1] * tau[r, 1]
        pt2 = P[0, 2] * tau[r, 0] + P[1, 2] * tau[r, 1]
        th = x[r, 0]
        p1 = x[r, 1]
        p2 = x[r, 2]
        v1 = x[r, 3]
        v2 = x[r, 4]
        for _ in range(substeps):
            k1, a1, b1 = _rhs3(p1, p2, v1, v2, pt0, pt1, pt2, h10, h20, h21, d0, d1, d2)
            w1 = v1 + ha * a1  # stage 2 velocities (= its phi rates)
            w2 = v2 + ha * b1
            k2, a2, b2 = _rhs3(p1 + ha * v1, p2 + ha * v2, w1, w2, pt0, pt1, pt2, h10, h20, h21, d0, d1, d2)
            y1 = v1 + ha * a2
            y2 = v2 + ha * b2
            k3, a3, b3 = _rhs3(p1 + ha * w1, p2 + ha * w2, y1, y2, pt0, pt1, pt2, h10, h20, h21, d0, d1, d2)
            z1 = v1 + h * a3
            z2 = v2 + h * b3
            k4, a4, b4 = _rhs3(p1 + h * y1, p2 + h * y2, z1, z2, pt0, pt1, pt2, h10, h20, h21, d0, d1, d2)
            th = th + c6 * (((k1 + 2.0 * k2) + 2.0 * k3) + k4)
            p1 = p1 + c6 * (((v1 + 2.0 * w1) + 2.0 * y1) + z1)
            p2 = p2 + c6 * (((v2 + 2.0 * w2) + 2.0 * y2) + z2)
            v1 = v1 + c6 * (((a1 + 2.0 * a2) + 2.0 * a3) + a4)
            v2 = v2 + c6 * (((b1 + 2.0 * b2) + 2.0 * b3) + b4)
        out[r, 0] = th
        out[r, 1] = p1
        out[r, 2] = p2
        out[r, 3] = v1
        out[r, 4] = v2


@numba.njit(**KERNEL_OPTIONS)
def computed_torque_rows(x, acc, H, D, P, out):  # pragma: no cover - compiled
    """tau = M(phi) (a - vdot_0) (7.42), M = (P B^{-1} P^T)^{-1}, vdot_0 = the torque-free vdot.

    x: (N, 2n-1) states; acc: (N, n-1) desired vdot; out: (N, n-1). M a + m(phi, v) of the
    chapter equals M (a - vdot_0) since vdot_0 = -M^{-1} m."""
    n = len(D)
    m = n - 1
    B, S, L, d, td, nv = _rhs_workspace(n)
    col = np.empty(n)
    K = np.empty((m, m))
    Lk = np.empty((m, m))
    dk = np.empty(m)
    rhs = np.empty(m)
    phi = np.empty(m)
    v = np.empty(m)
    for r in range(x.shape[0]):
        _load_row(x, r, n, phi, v)
        _inertia(phi, H, D, B, S)
        th1 = _theta1dot(B, v, D)
        _velocity_terms(th1, v, H, S, td, nv, D)
        for k in range(n):
            nv[k] = -nv[k]
        _ldl(B, L, d, n)
        _ldl_solve(L, d, nv, nv, n)
        for k in range(m):  # a - vdot_0
            s = 0.0
            for i in range(n):
                s += P[k, i] * nv[i]
            rhs[k] = acc[r, k] - s
        for c in range(m):  # K = P B^{-1} P^T = M^{-1}, column by column
            for i in range(n):
                col[i] = P[c, i]
            _ldl_solve(L, d, col, col, n)
            for k in range(m):
                s = 0.0
                for i in range(n):
                    s += P[k, i] * col[i]
                K[k, c] = s
        _ldl(K, Lk, dk, m)
        _ldl_solve(Lk, dk, rhs, rhs, m)
        for k in range(m):
            out[r, k] = rhs[k]
