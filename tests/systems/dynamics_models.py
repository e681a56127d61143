"""Test models for the Lagrangian reduction, and an independent reference integrator.

The reference integrates the *unreduced* constrained Euler-Lagrange equations (7.39)-(7.41)
as an index-reduced DAE

    [ B   -A ] [ qddot  ]   [ S tau - c(q, qdot) ]
    [ A^T  0 ] [ lambda ] = [ -Adot^T qdot       ]

where B qddot + c = d/dt (dL/dqdot)^T - (dL/dq)^T is obtained by sympy differentiating the
Lagrangian along time-dependent functions q(t) - no basis G, no n(q, qdot) formula and no
code of `systems.dynamics` is involved.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from nonholonomic_envs.systems.dynamics import LagrangianModel


def constrained_lagrange_rhs(model: LagrangianModel):
    """rhs(t, y, tau) for y = (q, qdot) of the constrained Euler-Lagrange DAE; also returns lambda."""
    n = model.n
    t = sp.Symbol("t")
    qf = [sp.Function(f"_q{i}")(t) for i in range(n)]
    to_f = dict(zip(model.q, qf))
    B = model.B.subs(to_f)
    U = sp.sympify(model.U).subs(to_f)
    qd_f = sp.Matrix([f.diff(t) for f in qf])
    L = (sp.Rational(1, 2) * qd_f.T * B * qd_f)[0, 0] - U
    EL = sp.Matrix([sp.diff(sp.diff(L, qd_f[i]), t) - sp.diff(L, qf[i]) for i in range(n)])
    qs = sp.symbols(f"qq0:{n}", real=True)
    qds = sp.symbols(f"qd0:{n}", real=True)
    qdds = sp.symbols(f"qdd0:{n}", real=True)
    back = {}
    for i in range(n):
        back[qf[i].diff(t, 2)] = qdds[i]
    EL = EL.subs(back)
    EL = EL.subs({qf[i].diff(t): qds[i] for i in range(n)}).subs({qf[i]: qs[i] for i in range(n)})
    Mfull = EL.jacobian(sp.Matrix(qdds))
    c = sp.simplify(EL - Mfull * sp.Matrix(qdds)) if n <= 3 else EL - Mfull * sp.Matrix(qdds)
    to_s = dict(zip(model.q, qs))
    S = model.S.subs(to_s)
    args = [qs, qds]
    fM = sp.lambdify(args, Mfull, "numpy")
    fc = sp.lambdify(args, c, "numpy")
    fS = sp.lambdify(args, S, "numpy")
    if model.A is not None:
        A = model.A.subs(to_s)
        Adot = sum((A.diff(qs[i]) * qds[i] for i in range(n)), sp.zeros(*A.shape))
        fA = sp.lambdify(args, A, "numpy")
        fAd = sp.lambdify(args, (Adot.T * sp.Matrix(qds)), "numpy")
        k = A.shape[1]
    else:
        k = 0

    def solve(y, tau):
        q, qd = y[:n], y[n:]
        Mv = np.asarray(fM(q, qd), dtype=float)
        rhs = np.asarray(fS(q, qd), dtype=float) @ np.asarray(tau, dtype=float) - np.asarray(fc(q, qd), dtype=float).ravel()
        if k == 0:
            return np.linalg.solve(Mv, rhs), np.zeros(0)
        Av = np.asarray(fA(q, qd), dtype=float)
        K = np.block([[Mv, -Av], [Av.T, np.zeros((k, k))]])
        r = np.concatenate([rhs, -np.asarray(fAd(q, qd), dtype=float).ravel()])
        sol = np.linalg.solve(K, r)
        return sol[:n], sol[n:]

    def rhs(t_, y, tau_fn):
        qdd, _ = solve(y, tau_fn(t_))
        return np.concatenate([y[n:], qdd])

    def multiplier(y, tau):
        return solve(y, tau)[1]

    def energy(y):
        q, qd = y[:n], y[n:]
        return float(
            0.5 * qd @ np.asarray(sp.lambdify([qs], model.B.subs(to_s), "numpy")(q), dtype=float) @ qd
            + float(sp.lambdify([qs], sp.sympify(model.U).subs(to_s), "numpy")(q))
        )

    return rhs, multiplier, energy


def offset_unicycle(mass=2.0, Ic=0.3, d=0.25, g_slope=1.5, symbolic=False):
    """A unicycle whose centre of mass lies d ahead of the wheel, on a slope (potential in x).

    Wheel contact (x, y), heading theta; centre of mass p_c = (x + d cos theta, y + d sin theta);
    T = 1/2 mass |p_c dot|^2 + 1/2 Ic thetadot^2, U = mass g_slope x_c; driving force along the
    heading at the wheel and steering torque: S = G; rolling constraint (7.25).
    B(q) is not constant and G^T B Gdot != 0, unlike the chapter's unicycle.
    """
    x, y, th = q = sp.symbols("x y theta", real=True)
    if symbolic:
        mass, Ic, d, g_slope = sp.symbols("m_c I_c d g_s", positive=True)
        params = (mass, Ic, d, g_slope)
    else:
        mass, Ic, d, g_slope = (sp.Float(v) for v in (mass, Ic, d, g_slope))
        params = ()
    xd, yd, thd = sp.symbols("xd yd thd", real=True)
    pc = sp.Matrix([x + d * sp.cos(th), y + d * sp.sin(th)])
    pcd = pc.jacobian(sp.Matrix(q)) * sp.Matrix([xd, yd, thd])
    T = sp.Rational(1, 2) * mass * (pcd.T * pcd)[0, 0] + sp.Rational(1, 2) * Ic * thd**2
    B = sp.simplify(sp.hessian(T, (xd, yd, thd)))
    G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
    A = sp.Matrix([sp.sin(th), -sp.cos(th), 0])
    model = LagrangianModel(q=q, B=B, S=G, A=A, U=mass * g_slope * pc[0], parameters=params)
    return model, G


def space_robot(masses=(10.0, 2.0, 1.5), inertias=(3.0, 0.4, 0.2), lengths=(1.2, 1.0, 0.8), coms=(0.6, 0.45, 0.4)):
    """The planar n-body space robot of sections 7.5.2 / 7.7, built from first principles.

    Body i spans joint i-1 to joint i (length l_i), its centre of mass at d_i from joint i-1.
    Positions are taken relative to the system centre of mass (zero linear momentum), and
    T = sum 1/2 m_i |r_i dot|^2 + 1/2 J_i theta_i dot^2 gives B(theta) by differentiation
    (not from (7.31)). Coordinates q = (theta_1, phi), theta = T q; constraint (7.30)
    1^T B thetadot = 0; joint torques P^T tau (7.32).
    Returns (model in q, G_q (7.33), B_theta (sympy, in theta symbols), theta symbols, P, T).
    """
    n = len(masses)
    th = sp.symbols(f"theta1:{n + 1}", real=True)
    thd = sp.symbols(f"thetad1:{n + 1}", real=True)
    e = [sp.Matrix([sp.cos(a), sp.sin(a)]) for a in th]
    p, base = [], sp.zeros(2, 1)
    for i in range(n):
        p.append(base + coms[i] * e[i])
        base = base + lengths[i] * e[i]
    mt = sum(masses)
    c = sum((masses[i] * p[i] for i in range(n)), sp.zeros(2, 1)) / mt
    Tkin = 0
    J = sp.Matrix(th)
    for i in range(n):
        r = p[i] - c
        rd = r.jacobian(J) * sp.Matrix(thd)
        Tkin += sp.Rational(1, 2) * masses[i] * (rd.T * rd)[0, 0] + sp.Rational(1, 2) * inertias[i] * thd[i] ** 2
    B_th = sp.hessian(sp.expand(Tkin), thd).applyfunc(lambda z: sp.trigsimp(sp.expand_trig(z)))
    P = sp.zeros(n - 1, n)
    for i in range(n - 1):
        P[i, i], P[i, i + 1] = -1, 1
    Tm = sp.Matrix(n, n, lambda i, j: 1 if j <= i else 0)  # theta = T q
    qsym = (sp.Symbol("theta_1", real=True),) + sp.symbols(f"phi1:{n}", real=True)
    theta_of_q = Tm * sp.Matrix(qsym)
    Bq = (Tm.T * B_th.subs(dict(zip(th, theta_of_q))) * Tm).applyfunc(sp.simplify)
    ones = sp.ones(n, 1)
    Aq = Tm.T * B_th.subs(dict(zip(th, theta_of_q))) * ones
    Sq = (P * Tm).T
    Smat = Tm[:, 1:]
    Bphi = B_th.subs(dict(zip(th, theta_of_q)))
    den = (ones.T * Bphi * ones)[0, 0]
    s_row = -(ones.T * Bphi * Smat) / den
    Gq = sp.Matrix.vstack(s_row, sp.eye(n - 1))
    model = LagrangianModel(q=qsym, B=Bq, S=Sq, A=Aq, U=0)
    return model, Gq, B_th, th, P, Tm
