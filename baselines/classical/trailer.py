"""Chained chart of the car with N zero-hooked trailers (7.28), and its agents (section 7.8.1).

The sufficient condition of section 7.8.1 fails for the N-trailer from N = 2, but the system
*can* be put in chained form by the general (Goursat) construction of refs. [41, 56]; the
chart used here is the flat-output one (Sordalen [41]: "(x, y) of the last trailer").

Notation. beta_0 = phi, l_0 = l, beta_i = theta_{i-1} - theta_i (i = 1..N), psi = theta_N, and
(x_N, y_N) = (x, y) - sum_j l_j (cos theta_j, sin theta_j) the last axle midpoint (N = 0: the
car's rear axle). With the front wheel as body -1 (speed u1 / cos phi), every body obeys
thetadot_i = v_{i-1} sin(beta_i) / l_i, v_i = v_{i-1} cos(beta_i), which is (7.28).

Chart. With h = g1 / L_{g1} x_N (so that L_h x_N = 1), L_{g1} x_N = cos(psi) prod_i cos(beta_i):

    z1 = x_N + sum_j l_j,   z_n = y_N,   z_{k-1} = L_h z_k  (k = n..3),   n = N + 4,

i.e. z_{n-j} = d^j y_N / d x_N^j along the motion with phi frozen (z_{n-1} = tan(psi),
z_{n-2} = tan(beta_N) / (l_N cos^3 psi), ...; N = 0 gives the car's chart of section 7.8.1).
Then z1dot = (L_{g1} x_N) u1 =: v1, z_kdot = z_{k-1} v1 (k >= 3) because z_3..z_n do not
depend on phi, and z2dot = (L_{g1} z2) u1 + (d z2 / d phi) u2 =: v2: the chained form (7.45).
The shift z1 = x_N + sum l_j puts the chart origin z = 0 at the env's goal (car at the origin,
train aligned with the x axis, phi = 0). `tests/classical/test_classical_trailer.py` checks in sympy,
from the env's own G(q), that this is exactly (7.45).

Numerics (no symbolic expressions at run time: they grow quickly with N):
* forward map q -> z: Taylor-mode integration of the flow of g1 (`flow_jet`, in the time of
  u1 = 1, where (7.28) is polynomial in the unit headings), re-parametrized by x_N. In the
  coordinates w = (y_N, psi, beta_1..beta_N) the flow of h reads (phi frozen, ' = d/dx_N)
      y_N' = tan psi,   psi' = tan(beta_N) / (l_N cos psi),
      beta_i' = (tan(beta_{i-1}) / (l_{i-1} cos beta_i) - tan(beta_i) / l_i) / (cos psi prod_{j>i} cos beta_j);
  and z_{n-j} = j! [y_N]_j (`tests/classical/test_classical_trailer.py` checks these against sympy);
* inverse z -> q (closed form, by recursion from the last trailer to the car): the jet
  (z_n, z_{n-1}, z_{n-2}/2!, ...) is the Taylor series of the last axle's path y_N(x_N); the
  unit tangent T_i of axle i's path gives theta_i, the previous axle is p_{i-1} = p_i + l_i T_i,
  and finally tan(phi) = l kappa_0 with kappa_0 the curvature of the car's path;
* the input map: u1 = v1 / (cos psi prod cos beta_i), u2 = phidot = v1 dphi/dx_N, with the
  path jet extended by z2dot = v2 (one more order; phi is affine in it).

Domain (where the chart is a diffeomorphism): cos(psi) != 0 and |beta_i| < pi/2, i = 0..N,
i.e. |theta_N| < pi/2 from the goal heading, no trailer at or past the jackknife
|theta_i - theta_{i-1}| = pi/2, and |phi| < pi/2. On it, z is triangular in
(x_N, y_N, psi, beta_N, ..., beta_1, phi) with nonzero diagonal (`jacobian_det`), and the
inverse above maps all of R^n back onto it (each tangent component along T_i is the speed
|p_i'| > 0, so every recovered |beta_i| < pi/2): the chart is global on the domain.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical import jets
from baselines.classical.base import decode_error, wrap
from baselines.classical.chained import ChainedChart
from baselines.classical.chained_feedback import ChainedSamsonAgent, SigmaExponentialAgent
from baselines.classical.openloop import OpenLoopAgent
from nonholonomic_envs.envs.observation import decode_angles, encoded_dim

__all__ = ["TrailerChart", "trailer_decode", "is_kinematic_trailer", "trailer_chart", "TrailerSamsonAgent", "TrailerExponentialAgent", "TrailerOpenLoopAgent"]


def is_kinematic_trailer(c: EnvConstants) -> bool:
    """NTrailer-v0, first order."""
    return c.system == "n_trailer" and c.order == 1 and c.m == 2


def trailer_decode(obs: np.ndarray, angle_mask) -> np.ndarray:
    """The configuration in the goal car's frame, (x, y, phi, theta_0..theta_N) (B, N+4).

    From an NTrailer-v0 observation: (x_e, y_e) and theta_0e from the goal-frame error, phi
    and the relative angles theta_i - theta_{i-1} from the shape entries that follow it
    (absolute: a goal with phi_f != 0 or a bent train is not what the chart's origin is).
    """
    obs = np.asarray(obs, dtype=float)
    e = decode_error(obs, angle_mask)
    k = encoded_dim(angle_mask)
    n = len(angle_mask)
    N = n - 4
    shape = decode_angles(obs[:, k : k + 2 * (N + 1)], (True,) * (N + 1))
    th0 = e[:, 3]
    thetas = th0[:, None] + np.concatenate([np.zeros((obs.shape[0], 1)), np.cumsum(shape[:, 1:], axis=-1)], axis=-1)
    return np.concatenate([e[:, :2], shape[:, :1], thetas], axis=-1)


class TrailerChart(ChainedChart):
    """Flat-output chained chart of the N-trailer (module docstring); N = 0 is the car.

    Configurations are goal-frame q = (x, y, phi, theta_0, ..., theta_N) (B, N+4).
    """

    def __init__(self, l: float, lengths=()) -> None:
        self.l = float(l)
        self.lengths = np.asarray(lengths, dtype=float).reshape(-1)
        self.N = int(self.lengths.shape[0])
        self.n = self.N + 4
        self.body = np.concatenate([[self.l], self.lengths])  # l_0 = l, l_1..l_N

    def default_timing(self, method: str) -> dict:
        """Planner defaults: how far z1 = x_N must move before the plan goes straight there.

        The planned z2 (steering) excursion grows like |dz_n| / |dz1|^(n-2): unless x_N must move
        by >= min_dz1 anyway, the linear plans go through an intermediate point z1_detour aside
        (section 7.8.1). N = 0 (the car): 2 / 2.5 m (polynomial), 2.5 / 3 m (piecewise), which
        keep |phi| inside the default stop pi/4 from the car tests' starts; N >= 1: 3 / 3.5 m
        and 3.5 / 4 m (not tuned further; see the agents' measured results in `TrailerOpenLoopAgent`).
        """
        far = self.N >= 1
        if method == "polynomial":
            return {"T": 10.0, "min_dz1": 3.0 if far else 2.0, "z1_detour": 3.5 if far else 2.5}
        if method == "piecewise":  # piecewise-constant v2 makes larger z2 excursions
            return {"T": 12.0, "min_dz1": 3.5 if far else 2.5, "z1_detour": 4.0 if far else 3.0}
        return {"t1": 2.0, "T": 6.0}

    # ----- coordinates --------------------------------------------------------------------
    def shape_coords(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x_N, y_N, psi, beta) with beta = (phi, beta_1..beta_N) (B, N+1), angles wrapped."""
        q = np.asarray(q, dtype=float)
        th = q[..., 3:]
        xN = q[..., 0] - np.sum(self.lengths * np.cos(th[..., 1:]), axis=-1)
        yN = q[..., 1] - np.sum(self.lengths * np.sin(th[..., 1:]), axis=-1)
        psi = wrap(th[..., -1])
        beta = np.concatenate([wrap(q[..., 2:3]), wrap(-np.diff(th, axis=-1))], axis=-1)
        return xN, yN, psi, beta

    def drive_gain(self, q: np.ndarray) -> np.ndarray:
        """L_{g1} x_N = cos(psi) prod_{i>=1} cos(beta_i): x_N dot per unit u1."""
        _, _, psi, beta = self.shape_coords(q)
        return np.cos(psi) * np.prod(np.cos(beta[..., 1:]), axis=-1)

    def flow_jet(self, q: np.ndarray, order: int) -> np.ndarray:
        """d^j y_N / d x_N^j, j = 0..order, along the flow of g1 from q (phi frozen) (B, order + 1).

        Taylor-mode integration in the time tau of u1 = 1, where (7.28) is polynomial in the
        unit headings T_i = (cos theta_i, sin theta_i): with v_0 = 1,
            T_i' = w_i J T_i,  w_0 = tan(phi) / l,  w_i = v_{i-1} (T_i x T_{i-1}) / l_i,
            v_i = v_{i-1} (T_i . T_{i-1}),  p_N' = v_N T_N;
        every coefficient is exact after one pass (products only). Then y_N is re-parametrized
        by x_N: d^{j+1} y / dx^{j+1} = (d/dtau d^j y / dx^j) / x_N' (x_N' = v_N cos psi != 0).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        B, N, K = q.shape[0], self.N, int(order)
        xN, yN, _, _ = self.shape_coords(q)
        th = q[:, 3:]
        T = np.zeros((B, N + 1, 2, K + 1))
        T[:, :, 0, 0], T[:, :, 1, 0] = np.cos(th), np.sin(th)
        P = np.zeros((B, 2, K + 1))
        P[:, 0, 0], P[:, 1, 0] = xN, yN
        V = np.zeros((B, N + 1, K + 1))
        V[:, 0, 0] = 1.0
        W = np.zeros((B, N + 1, K + 1))
        W[:, 0, 0] = np.tan(q[:, 2]) / self.l
        C = np.zeros((B, N + 1, K + 1))
        D = np.zeros((B, N + 1, K + 1))
        c = jets.coef
        for k in range(K):
            if N:
                a, b = T[:, 1:], T[:, :-1]
                C[:, 1:, k] = c(a[:, :, 0], b[:, :, 1], k) - c(a[:, :, 1], b[:, :, 0], k)
                D[:, 1:, k] = c(a[:, :, 0], b[:, :, 0], k) + c(a[:, :, 1], b[:, :, 1], k)
                for i in range(1, N + 1):
                    V[:, i, k] = c(V[:, i - 1], D[:, i], k)
                    W[:, i, k] = c(V[:, i - 1], C[:, i], k) / self.body[i]
            T[:, :, 0, k + 1] = -c(W, T[:, :, 1], k) / (k + 1)
            T[:, :, 1, k + 1] = c(W, T[:, :, 0], k) / (k + 1)
            P[:, :, k + 1] = c(V[:, N : N + 1], T[:, N], k) / (k + 1)
        out = np.empty((B, K + 1))
        out[:, 0] = P[:, 1, 0]
        r = jets.recip(jets.deriv(P[:, 0]))
        d = jets.mul(jets.deriv(P[:, 1]), r)
        for j in range(1, K + 1):
            out[:, j] = d[:, 0]
            if j < K:
                d = jets.mul(jets.deriv(d), r)
        return out

    def to_z(self, q):
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = self.n
        dY = self.flow_jet(q, n - 2)
        z = np.empty(q.shape[:-1] + (n,))
        z[:, 0] = self.shape_coords(q)[0] + np.sum(self.lengths)
        z[:, 1:] = dY[:, ::-1]
        return z

    def goal_z(self) -> np.ndarray:
        return np.zeros(self.n)

    def _unfold(self, z: np.ndarray, top: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Inverse recursion: q (B, N+4) from z, and dphi/dx_N if `top` = [y_N]_{n-1} is given."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        B, n, N = z.shape[0], self.n, self.N
        K = n - 2 if top is None else n - 1
        X = np.zeros((B, K + 1))
        X[:, 0] = z[:, 0] - np.sum(self.lengths)
        X[:, 1] = 1.0
        Y = np.zeros((B, K + 1))
        for j in range(n - 1):
            Y[:, j] = z[:, n - 1 - j] / math.factorial(j)
        if top is not None:
            Y[:, n - 1] = top
        thetas = [None] * (N + 1)
        for i in range(N, -1, -1):
            dX, dY = jets.deriv(X), jets.deriv(Y)
            inv = jets.power(jets.mul(dX, dX) + jets.mul(dY, dY), -0.5)
            Tx, Ty = jets.mul(dX, inv), jets.mul(dY, inv)
            thetas[i] = np.arctan2(Ty[:, 0], Tx[:, 0])
            if i == 0:
                pos = (X[:, 0], Y[:, 0])
                # curvature of the car's path: (x'y'' - y'x'') / |p'|^3
                ddX, ddY = jets.deriv(dX), jets.deriv(dY)
                k2 = ddX.shape[-1]
                kappa = jets.mul(jets.mul(dX[:, :k2], ddY) - jets.mul(dY[:, :k2], ddX), jets.mul(jets.mul(inv, inv), inv)[:, :k2])
                break
            X = X[:, :-1] + self.lengths[i - 1] * Tx
            Y = Y[:, :-1] + self.lengths[i - 1] * Ty
        # unwrap: theta_{i-1} - theta_i in (-pi/2, pi/2) by construction
        th = np.empty((B, N + 1))
        th[:, N] = thetas[N]
        for i in range(N, 0, -1):
            th[:, i - 1] = th[:, i] + wrap(thetas[i - 1] - thetas[i])
        lk = self.l * kappa[:, 0]
        phi = np.arctan(lk)
        dphi = self.l * kappa[:, 1] / (1.0 + lk**2) if top is not None else None
        q = np.concatenate([pos[0][:, None], pos[1][:, None], phi[:, None], th], axis=-1)
        return q, phi, dphi

    def from_z(self, z) -> np.ndarray:
        """The inverse chart: goal-frame q (B, N+4) on the domain, from any z in R^n."""
        return self._unfold(z, None)[0]

    def inputs(self, z, v):
        """(u1, u2) realizing chained inputs (v1, v2) at z; 0 where z is not finite."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        v = np.atleast_2d(np.asarray(v, dtype=float))
        B = z.shape[0]
        ok = np.all(np.isfinite(z), axis=-1)
        zz = np.where(ok[:, None], z, 0.0)
        # dphi/dx_N is affine in the top coefficient [y_N]_{n-1}: evaluate at 0 and 1
        q, _, d = self._unfold(np.concatenate([zz, zz]), np.concatenate([np.zeros(B), np.ones(B)]))
        P, Q = d[:B], d[B:] - d[:B]
        v1, v2 = np.broadcast_to(v[..., 0], (B,)), np.broadcast_to(v[..., 1], (B,))
        # z2dot = (n-1)! [y_N]_{n-1} v1 = v2
        u2 = P * v1 + Q * v2 / math.factorial(self.n - 1)
        u1 = v1 / self.drive_gain(q[:B])
        u = np.stack([u1, u2], axis=-1)
        return np.where(ok[:, None] & np.isfinite(u), u, 0.0)

    def jacobian_det(self, q: np.ndarray) -> np.ndarray:
        """det dz/dq: the product of the triangular diagonal (module docstring), closed form.

        In the order (x_N, y_N, psi, beta_N, ..., beta_1, phi) the chart is triangular; the
        diagonal is 1, 1, d z_{n-1}/d psi = sec^2 psi, and each further coordinate gains the
        factor d(w_k')/d(w_{k+1}) of the chain (sec^2 beta_{i-1} / (l_{i-1} cos(psi) prod_{j>=i}
        cos beta_j), with sec^2 phi for beta_0 = phi). The map q -> (x_N, y_N, psi, beta) has
        determinant +-1 (unit triangular up to the order and signs of the angles).
        """
        _, _, psi, beta = self.shape_coords(q)
        c = np.cos(psi)
        d = 1.0 / c**2
        total = d.copy()
        tail = c
        for i in range(self.N, -1, -1):  # z coordinate driven by beta_i
            d = d / (np.cos(beta[..., i]) ** 2 * self.body[i] * tail)
            total = total * d
            if i >= 1:
                tail = tail * np.cos(beta[..., i])
        return total


# ----- agents ---------------------------------------------------------------------------------
def trailer_chart(c: EnvConstants) -> TrailerChart:
    """The chart of the env's documented geometry (params.l and the trailer lengths)."""
    return TrailerChart(float(c.params.l), c.extra["trailer_lengths"])


class _TrailerDecode:
    def decode(self, obs):
        return trailer_decode(obs, self.constants.angle_mask)


class TrailerSamsonAgent(_TrailerDecode, ChainedSamsonAgent):
    """`ChainedSamsonAgent` (n = N + 4) on the N-trailer's flat-output chart.

    Too slow for the 40 s episode (algebraic convergence, and the law does not know the
    steering stop, which it reaches from some starts). Measured max |q - q_f| after 60 s, dt =
    0.05, starts x, y in [-2, 2], phi in [-0.2, 0.2], headings in [-0.3, 0.3] (seeds 0-3):
    N = 1: 0.30, 0.78, 0.29, 0.29; N = 2: 0.80, 1.83, 0.81, 0.79; N = 3: 1.21, 2.04, 0.73, 0.64.
    """

    def __init__(self, constants: EnvConstants, **kwargs) -> None:
        super().__init__(constants, trailer_chart(constants), **kwargs)


class TrailerExponentialAgent(_TrailerDecode, SigmaExponentialAgent):
    """`SigmaExponentialAgent` (n = N + 4) on the N-trailer's flat-output chart.

    Registered for N = 0 only: with trailers the law's steering demand hits the stop
    (measured, starts as in `TrailerSamsonAgent`, 40 s: N = 1 max |q - q_f| 0.59, 0.015,
    0.79, 0.59 (seeds 0-3); N = 2: 2 of 3 starts leave the arena, the third ends at 0.12).
    """

    def __init__(self, constants: EnvConstants, **kwargs) -> None:
        super().__init__(constants, trailer_chart(constants), **kwargs)


class TrailerOpenLoopAgent(_TrailerDecode, OpenLoopAgent):
    """Open-loop chained-form steering (section 7.8.1) of the N-trailer.

    A plan in z never leaves the chart (its inverse maps all of R^n into the domain, so it
    never jackknifes), but two things break it in the env: (1) backing a trailer is unstable,
    so the O(dt^2) zero-order-hold error of the replayed inputs grows along backward legs;
    (2) the steering stop |phi| <= phi_max = pi/4 is not in the chained model: where a plan
    asks for more steering the stop holds phi, the train leaves the plan and may jackknife.
    Measured max |q - q_f| (starts as in `TrailerSamsonAgent`, seeds 0-2, 40 s unless said):
      dt = 0.05 (default): sinusoidal N = 1: 0.054, 3.9, 0.038; N = 2: 3.3, 3.3, 1.2; N = 3:
        0.88, 1.8, 0.95 (plans time-scaled x21-x595 to respect u_max: unfinished);
        polynomial N = 1: 0.96, 0.78, 0.084; N = 2: jackknife after the steering stop (every
        seed); N = 3: jackknife, jackknife, 2.05; piecewise N = 1: 0.70, 0.39, 0.066; N = 2: jackknife, jackknife, 0.62;
        N = 3: jackknife, jackknife, 2.5.
      dt = 0.01: sinusoidal N = 1: 2.2e-3 (seed 0, 40 s), 9.2e-3 (seed 1, 200 s).
    So only sinusoidal steering with one trailer and a fine control period parks the train
    (`tests/classical/test_classical_trailer.py::test_sinusoidal_parks_one_trailer_at_fine_dt`).
    """

    def __init__(self, constants: EnvConstants, method: str, **timing) -> None:
        super().__init__(constants, trailer_chart(constants), method, **timing)
