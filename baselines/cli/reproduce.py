"""`nonholonomic-envs reproduce --out DIR [--fast]`: the chapter's case studies (section 7.8).

Every number is measured by running the registered agents in the registered envs
(`gym.make`, `make_agent`, `env.step`); nothing is copied from the chapter. Writes the
figures and DIR/reproduce.json. Sections:

* unicycle (section 7.8.2 / 7.8.4, Figs. 7.9-7.11, 7.13-7.14): cases I q0 = (-1, 3, pi/3) and
  II q0 = (1, 3, pi/3) to the origin with the open-loop `sinusoidal`, `piecewise`,
  `polynomial` steering and the `samson` (time-varying) and `hybrid` feedback. JSON keys
  unicycle.<case>.<method>.{final_error, path_length, duration, peak_u, success}.
  path_length is the exact arc length of the zero-order-hold flow, sum |v_k| dt.
* ppr (section 7.8.2, Fig. 7.12): q0 = (1, 1, pi/3) to qf = (2, 1, 2 pi/3) with the
  `holonomy` agent (square cycle, T = 4 s). JSON ppr.{delta, gamma_at_delta_deg (measured in
  the env over the cycle), gamma_at_delta_deg_solve_ivp (the same square integrated
  independently from (7.37)), final_error}.
* space_robot (section 7.8.4, Figs. 7.15-7.18): three bodies, (30, -30, 30) deg to
  (90, 30, -30) deg, k_phi = k_theta = 1, agent `holonomy`. JSON space_robot.{t1,
  theta1_t1_deg (both measured in the env; t1 on the dt grid), theta1_t1_deg_solve_ivp,
  holonomy_needed_deg, delta_deg, n_cycles, final_error_deg}.

Sections whose env is not registered in this installation are listed under "skipped".
--fast uses dt = 0.05 and a 20 s feedback horizon (for the test suite); the default run
uses dt = 0.01 and 60 s.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

UNICYCLE_CASES = {"I": (-1.0, 3.0, math.pi / 3), "II": (1.0, 3.0, math.pi / 3)}
UNICYCLE_OPEN_LOOP = ("sinusoidal", "piecewise", "polynomial")
UNICYCLE_FEEDBACK = ("samson", "hybrid")
FIGURE_OF = {"sinusoidal": "7.9", "piecewise": "7.10", "polynomial": "7.11", "samson": "7.13", "hybrid": "7.14"}
TITLE_OF = {
    "sinusoidal": "sinusoidal open-loop control",
    "piecewise": "piecewise-constant open-loop control",
    "polynomial": "polynomial open-loop control",
    "samson": "time-varying feedback (Samson-type)",
    "hybrid": "hybrid feedback",
}


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("reproduce", help="regenerate the chapter's case studies (section 7.8): figures + reproduce.json")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--fast", action="store_true", help="coarser dt and shorter horizons (a quick check)")
    p.add_argument("--only", nargs="*", default=None, help="sections to run (default: all available)")
    return p


# ----- running agents ------------------------------------------------------------------------
def rollout(env_id: str, agent_name: str, q0, steps: int, env_kwargs: dict | None = None, goal=None) -> dict[str, np.ndarray]:
    """Run `agent_name` in a fresh `env_id` from q0 for exactly `steps` steps (no early end)."""
    import nonholonomic_envs  # noqa: F401
    from baselines.agents import make_agent

    kw = {"terminate_on_success": False, **(env_kwargs or {})}
    env = gym.make(env_id, max_episode_steps=steps, **kw)
    try:
        agent = make_agent(agent_name, env)
        options = {"state": list(q0)}
        if goal is not None:
            options["goal"] = list(goal)
        obs, info = env.reset(seed=0, options=options)
        u = env.unwrapped
        qs, ts, errs, acts = [u.state.copy()], [0.0], [info["error"]], []
        start = True
        for _ in range(steps):
            a, _ = agent.predict(obs[None], episode_start=np.array([start]), deterministic=True)
            start = False
            obs, _, term, trunc, info = env.step(a[0])
            acts.append(np.clip(np.asarray(a[0], dtype=float), -u.u_max, u.u_max))
            qs.append(u.state.copy()); ts.append(u.t); errs.append(info["error"])
            if term or trunc:
                break
        return {"q": np.asarray(qs), "t": np.asarray(ts), "error": np.asarray(errs), "u": np.asarray(acts),
                "dt": u.dt, "success": bool(info["is_success"]), "agent": agent}
    finally:
        env.close()


# ----- unicycle ---------------------------------------------------------------------------------
def _draw_unicycle(ax, q, size=0.18, **kw):
    x, y, th = q
    pts = np.array([[size, 0.0], [-0.6 * size, 0.45 * size], [-0.6 * size, -0.45 * size]])
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    p = pts @ R.T + [x, y]
    ax.fill(p[:, 0], p[:, 1], **kw)


def reproduce_unicycle(out: Path, fast: bool) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = 0.05 if fast else 0.01
    horizon_fb = 20.0 if fast else 60.0
    res: dict[str, Any] = {"dt": dt, "feedback_horizon": horizon_fb, "goal": [0.0, 0.0, 0.0],
                           "cases": {k: list(v) for k, v in UNICYCLE_CASES.items()}}
    trajs: dict[tuple[str, str], dict] = {}
    for case, q0 in UNICYCLE_CASES.items():
        res[case] = {}
        for method in UNICYCLE_OPEN_LOOP + UNICYCLE_FEEDBACK:
            if method in UNICYCLE_OPEN_LOOP:
                # the plan is made at the first step: run long enough for any time scaling
                probe = rollout("Unicycle-v0", method, q0, 1, {"dt": dt})
                k_plan = probe["agent"].plans[0].shape[0]
                steps = k_plan + int(round(1.0 / dt))
            else:
                steps = int(round(horizon_fb / dt))
            tr = rollout("Unicycle-v0", method, q0, steps, {"dt": dt})
            trajs[(case, method)] = tr
            path_length = float(np.sum(np.abs(tr["u"][:, 0])) * dt)
            res[case][method] = {
                "final_error": float(tr["error"][-1]),
                "path_length": path_length,
                "duration": float(tr["t"][-1]),
                "peak_u": np.max(np.abs(tr["u"]), axis=0).tolist(),
                "success": tr["success"],
            }
            if method in UNICYCLE_OPEN_LOOP:
                res[case][method]["plan_steps"] = int(tr["agent"].plans[0].shape[0])
                res[case][method]["time_scale"] = float(tr["agent"].scales[0])
            else:
                res[case][method]["error_at_20s"] = float(tr["error"][min(len(tr["error"]) - 1, int(round(20.0 / dt)))])

    out.mkdir(parents=True, exist_ok=True)
    figures = []
    for method in UNICYCLE_OPEN_LOOP + UNICYCLE_FEEDBACK:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
        for ax, case in zip(axes, UNICYCLE_CASES):
            tr = trajs[(case, method)]
            q = tr["q"]
            ax.plot(q[:, 0], q[:, 1], "-", color="tab:orange", lw=1.5)
            idx = np.linspace(0, len(q) - 1, 13).astype(int)
            for i in idx:
                _draw_unicycle(ax, q[i], color="tab:blue", alpha=0.55)
            _draw_unicycle(ax, q[0], color="tab:blue")
            _draw_unicycle(ax, [0.0, 0.0, 0.0], color="tab:green")
            ax.plot(0, 0, "*", color="tab:green", ms=12)
            r = res[case][method]
            ax.set_title(f"case {case}: q0 = ({q[0, 0]:g}, {q[0, 1]:g}, pi/3)\n"
                         f"final |e| = {r['final_error']:.2g}, path length {r['path_length']:.2f} m", fontsize=9)
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
            ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]")
        fig.suptitle(f"Unicycle, {TITLE_OF[method]} (cf. chapter Fig. {FIGURE_OF[method]}), agent `{method}`, dt = {dt:g} s")
        fig.tight_layout()
        f = out / f"unicycle_{method}.png"
        fig.savefig(f, dpi=100)
        plt.close(fig)
        figures.append(f.name)

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, case in zip(axes, UNICYCLE_CASES):
        for method in UNICYCLE_OPEN_LOOP + UNICYCLE_FEEDBACK:
            tr = trajs[(case, method)]
            ax.semilogy(tr["t"], np.maximum(tr["error"], 1e-12), label=method, lw=1.3)
        ax.set_title(f"case {case}")
        ax.set_xlabel("t [s]"); ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("|e| (goal-frame error norm)")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"Unicycle: error vs time, open loop and feedback (dt = {dt:g} s)")
    fig.tight_layout()
    f = out / "unicycle_error.png"
    fig.savefig(f, dpi=100)
    plt.close(fig)
    figures.append(f.name)
    res["figures"] = figures
    return res


# ----- PPR --------------------------------------------------------------------------------------
PPR_Q0 = (1.0, 1.0, math.pi / 3)
PPR_QF = (2.0, 1.0, 2 * math.pi / 3)


def _ppr_ivp_square(q0, delta: float, T: float = 4.0, l: float = 1.0, w: float = 1.0) -> np.ndarray:
    """Independent check: integrate (7.37) itself (joint space) along the chapter's square."""
    from scipy.integrate import solve_ivp

    k2 = (l / w) ** 2

    def G(q):
        s3, c3 = math.sin(q[2]), math.cos(q[2])
        return np.array([[1 + k2 * c3 * c3, k2 * s3 * c3], [k2 * s3 * c3, 1 + k2 * s3 * s3], [-(l / w ** 2) * s3, (l / w ** 2) * c3]]) / (1 + k2)

    q = np.asarray(q0, dtype=float)
    v = 4 * delta / T
    for u in ([v, 0.0], [0.0, v], [-v, 0.0], [0.0, -v]):
        q = solve_ivp(lambda t, x, u=np.array(u): G(x) @ u, (0, T / 4), q, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    return q


def reproduce_ppr(out: Path, fast: bool) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from baselines.classical.holonomy import ppr_alpha, ppr_holonomy

    tr = rollout("PPR-v0", "holonomy", PPR_Q0, 120, {}, goal=PPR_QF)
    agent = tr["agent"]
    delta, ccw = agent.sides[0]
    k0 = int(agent.plan_start[0])
    k1 = k0 + agent.plans[0].shape[0]
    q = tr["q"]
    gamma = float(q[k1, 2] - q[k0, 2])
    ivp = _ppr_ivp_square(q[k0], delta)
    res = {
        "q0": list(PPR_Q0), "qf": list(PPR_QF), "T": 4.0, "dt": tr["dt"],
        "delta": float(delta), "counter_clockwise": bool(ccw),
        "gamma_at_delta_deg": math.degrees(gamma),
        "gamma_at_delta_deg_solve_ivp": math.degrees(ivp[2] - q[k0, 2]),
        "final_error": float(tr["error"][-1]), "success": tr["success"],
        "probe_and_approach_steps": k0,
    }
    out.mkdir(parents=True, exist_ok=True)
    l = 1.0
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10.5, 4.4))
    ee = np.stack([q[:, 0] + l * np.cos(q[:, 2]), q[:, 1] + l * np.sin(q[:, 2])], axis=-1)
    ax1.plot(ee[:, 0], ee[:, 1], "-", color="tab:orange", lw=1.8, label="end effector")
    for i in np.linspace(k0, k1, 9).astype(int):
        ax1.plot([q[i, 0], ee[i, 0]], [q[i, 1], ee[i, 1]], "-", color="tab:blue", alpha=0.6, lw=2)
        ax1.plot(q[i, 0], q[i, 1], "s", color="tab:blue", ms=5, alpha=0.6)
    ax1.plot(q[:, 0], q[:, 1], ":", color="tab:blue", lw=1, label="(q1, q2)")
    ax1.set_aspect("equal", adjustable="datalim"); ax1.grid(alpha=0.3); ax1.legend(fontsize=8)
    ax1.set_xlabel("x [m]"); ax1.set_ylabel("y [m]")
    ax1.set_title(f"Cartesian motion: square of side {delta:.4f} m", fontsize=9)
    t = tr["t"]
    for j, name in enumerate(("q1 [m]", "q2 [m]", "q3 [rad]")):
        ax2.plot(t, q[:, j], label=name)
    ax2.axvspan(t[k0], t[k1], color="0.9", label="square cycle")
    ax2.set_xlabel("t [s]"); ax2.grid(alpha=0.3); ax2.legend(fontsize=8)
    ax2.set_title(f"joint motion: q3 {math.degrees(q[0, 2]):.1f} -> {math.degrees(q[-1, 2]):.4f} deg", fontsize=9)
    fig.suptitle("PPR robot, holonomy-angle reconfiguration (cf. chapter Fig. 7.12), agent `holonomy`")
    fig.tight_layout()
    fig.savefig(out / "ppr_reconfiguration.png", dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    ds = np.linspace(-3.0, 3.0, 301)
    a = ppr_alpha(1.0, 1.0)
    ax.plot(ds, [math.degrees(ppr_holonomy(q[k0, 2], d, a)) for d in ds], color="tab:purple", label="closed form (corrected (7.50))")
    ax.plot([delta], [res["gamma_at_delta_deg"]], "o", color="tab:red", label=f"simulated: Delta = {delta:.4f}")
    ax.axhline(60.0, color="0.5", ls="--", lw=1)
    ax.set_xlabel("Delta [m]"); ax.set_ylabel("holonomy angle gamma [deg]"); ax.grid(alpha=0.3); ax.legend(fontsize=8)
    ax.set_title(f"PPR: holonomy of the counter-clockwise square from q3 = {math.degrees(q[k0, 2]):.3f} deg", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "ppr_holonomy.png", dpi=100)
    plt.close(fig)
    res["figures"] = ["ppr_reconfiguration.png", "ppr_holonomy.png"]
    return res


# ----- three-body space robot -----------------------------------------------------------------------
SPACE_Q0_DEG = (30.0, -30.0, 30.0)
SPACE_QF_DEG = (90.0, 30.0, -30.0)


def _chain_points(system, q: np.ndarray) -> np.ndarray:
    """Joint/end points of the chain (n + 1, 2) with the system centre of mass at the origin."""
    th = system.theta(q)
    l, d, m = system.lengths, system.com_offsets, system.masses
    pts = [np.zeros(2)]
    for i in range(len(th)):
        pts.append(pts[-1] + l[i] * np.array([math.cos(th[i]), math.sin(th[i])]))
    pts = np.asarray(pts)
    com = sum(m[i] * (pts[i] + d[i] * (pts[i + 1] - pts[i]) / l[i]) for i in range(len(th))) / m.sum()
    return pts - com


def reproduce_space_robot(out: Path, fast: bool) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.integrate import solve_ivp

    from baselines.classical.holonomy import space_square_holonomy

    dt = 0.05 if fast else 0.01
    q0, qf = np.radians(SPACE_Q0_DEG), np.radians(SPACE_QF_DEG)
    steps = int(round((30.0 if fast else 40.0) / dt))
    import nonholonomic_envs  # noqa: F401
    from baselines.agents import make_agent

    env = gym.make("SpaceRobot-v0", terminate_on_success=False, max_episode_steps=steps, dt=dt)
    try:
        agent = make_agent("holonomy", env, goal=qf)
        obs, info = env.reset(options={"state": q0, "goal": qf})
        qs, ts, stage = [env.unwrapped.state.copy()], [0.0], [1]
        for k in range(steps):
            a, _ = agent.predict(obs[None], episode_start=np.array([k == 0]))
            obs, _, _, _, info = env.step(a[0])
            qs.append(env.unwrapped.state.copy()); ts.append(env.unwrapped.t); stage.append(int(agent.stage[0]))
            if agent.stage[0] == 3:
                break
        system = env.unwrapped.system
    finally:
        env.close()
    q, t, stage = np.unwrap(np.asarray(qs), axis=0), np.asarray(ts), np.asarray(stage)
    t1 = float(agent.t1[0])
    k1 = int(round(t1 / dt))
    theta1_t1 = float(agent.theta1_t1[0])
    gamma = float(qf[0] - theta1_t1)
    delta, cycles = float(agent.delta[0]), int(agent.cycles[0])
    # independent check of phase 1: solve_ivp of (7.52)-(7.54) under u = (1, -1) until the shape
    ivp = solve_ivp(lambda tt, x: [float(system.s(x[None])[0] @ [1.0, -1.0]), 1.0, -1.0], (0.0, math.radians(60.0)), q0,
                    method="DOP853", rtol=1e-12, atol=1e-13)
    final_err = np.degrees(np.abs((q[-1] - qf + np.pi) % (2 * np.pi) - np.pi))
    res = {
        "q0_deg": list(SPACE_Q0_DEG),
        "qf_deg": list(SPACE_QF_DEG),
        "dt": dt,
        "k_phi": agent.k_phi,
        "k_theta": agent.k_theta,
        "t1": t1,
        "theta1_t1_deg": math.degrees(theta1_t1),
        "t1_continuous": math.radians(60.0),
        "theta1_t1_deg_solve_ivp": math.degrees(ivp.y[0, -1]),
        "holonomy_needed_deg": math.degrees(gamma),
        "delta_deg": math.degrees(delta),
        "n_cycles": cycles,
        "holonomy_per_cycle_deg": math.degrees(space_square_holonomy(system, qf[1:], delta)),
        "final_error_deg": float(np.linalg.norm(final_err)),
        "duration": float(t[-1]),
    }
    out.mkdir(parents=True, exist_ok=True)
    names = ("theta_1", "phi_1", "phi_2")

    def evolution(mask, fname, title):
        fig, ax = plt.subplots(figsize=(6.4, 4))
        for j in range(3):
            ax.plot(t[mask], np.degrees(q[mask, j]), label=names[j])
        ax.set_xlabel("t [s]")
        ax.set_ylabel("[deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(title, fontsize=9)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=100)
        plt.close(fig)

    idx = np.arange(len(t))
    evolution(
        idx <= k1,
        "space_robot_phase1.png",
        f"Three-body space robot, phase 1 (cf. Fig. 7.15): t1 = {t1:.3f} s, theta_1(t1) = {math.degrees(theta1_t1):.2f} deg",
    )
    evolution(idx >= k1, "space_robot_phase2.png", f"Phase 2 (cf. Fig. 7.17): {cycles} square cycle(s) of side {math.degrees(delta):.2f} deg")
    fig, ax = plt.subplots(figsize=(6.4, 4))
    ds = np.radians(np.linspace(-180, 180, 181))
    ax.plot(np.degrees(ds), [math.degrees(space_square_holonomy(system, qf[1:], d)) for d in ds], color="tab:purple", label="one square cycle")
    ax.axhline(math.degrees(gamma) / cycles, color="0.5", ls="--", lw=1, label=f"needed per cycle: {math.degrees(gamma):.2f}/{cycles} deg")
    ax.plot([math.degrees(delta)], [res["holonomy_per_cycle_deg"]], "o", color="tab:red", label=f"Delta = {math.degrees(delta):.2f} deg")
    ax.set_xlabel("Delta [deg]")
    ax.set_ylabel("holonomy angle of theta_1 [deg]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Holonomy angle vs square side from phi_f = (30, -30) deg (cf. Fig. 7.16)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "space_robot_holonomy.png", dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    frames = np.unique(np.concatenate([np.linspace(0, k1, 6).astype(int), np.linspace(k1, len(t) - 1, 9).astype(int)]))
    cmap = plt.get_cmap("viridis")
    for n_f, i in enumerate(frames):
        pts = _chain_points(system, q[i])
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=cmap(n_f / max(1, len(frames) - 1)), lw=2, ms=3, alpha=0.8)
        ax.text(*(0.5 * (pts[0] + pts[1])), str(n_f + 1), fontsize=8)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Stroboscopic view (cf. Fig. 7.18); labels on body 1", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "space_robot_strobe.png", dpi=100)
    plt.close(fig)
    res["figures"] = ["space_robot_phase1.png", "space_robot_holonomy.png", "space_robot_phase2.png", "space_robot_strobe.png"]
    return res


SECTIONS: dict[str, tuple[str, Callable[[Path, bool], dict]]] = {
    "unicycle": ("Unicycle-v0", reproduce_unicycle),
    "ppr": ("PPR-v0", reproduce_ppr),
    "space_robot": ("SpaceRobot-v0", reproduce_space_robot),
}


def reproduce(out: Path, fast: bool = False, only: list[str] | None = None) -> dict[str, Any]:
    import nonholonomic_envs  # noqa: F401

    names = list(SECTIONS) if not only else only
    unknown = [s for s in names if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown section(s) {unknown}; available: {list(SECTIONS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {"fast": bool(fast), "skipped": {}}
    for name in names:
        env_id, fn = SECTIONS[name]
        if env_id not in gym.registry:
            data["skipped"][name] = f"{env_id} is not registered in this installation"
            continue
        data[name] = fn(out, fast)
    (out / "reproduce.json").write_text(json.dumps(data, indent=2))
    return data


def _summary(data: dict) -> list[str]:
    lines = []
    uni = data.get("unicycle")
    if uni:
        for case in UNICYCLE_CASES:
            for method, r in uni[case].items():
                lines.append(f"unicycle case {case:<2} {method:<11} final error {r['final_error']:.3g}  path length {r['path_length']:.3f} m")
    ppr = data.get("ppr")
    if ppr:
        lines.append(f"ppr delta {ppr['delta']:.5f}  gamma at delta {ppr['gamma_at_delta_deg']:.5f} deg  final error {ppr['final_error']:.3g}")
    sr = data.get("space_robot")
    if sr:
        lines.append(
            f"space robot t1 {sr['t1']:.3f} s  theta1(t1) {sr['theta1_t1_deg']:.3f} deg  holonomy needed {sr['holonomy_needed_deg']:.3f} deg  "
            f"delta {sr['delta_deg']:.3f} deg x {sr['n_cycles']}  final error {sr['final_error_deg']:.3g} deg"
        )
    for k, v in data.get("skipped", {}).items():
        lines.append(f"skipped {k}: {v}")
    return lines


def run(args: argparse.Namespace) -> int:
    data = reproduce(args.out, fast=args.fast, only=args.only)
    for line in _summary(data):
        print(line)
    print(f"wrote {Path(args.out) / 'reproduce.json'}")
    return 0
