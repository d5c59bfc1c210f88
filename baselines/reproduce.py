"""``coop-push reproduce --out DIR``: the paper's Section IV simulation (Figs. 2-9).

Set-up: the paper task (``X_r = sin t``, ``Y_r = cos t``, ``theta_r = 0.5 sin t``, start at
``(1, 0.5, 0.2)`` at rest), the ``paper`` uncertainty (friction force and torque scaled by
U[0.5, 1.5]), three fingers, unbounded finger forces (``f_max=None``, ``action_mode='force'``),
no termination; the ``baseline`` policy (NN-H-infinity + minimax LP) with the paper's K1, K2,
``Q = 100 I6``, ``R = rho^2 I3``, for rho = 0.3, 0.1 and 0.05.

Each rho runs at the longest period of (10, 5, 2, 1, 0.5, 0.2, 0.1) ms at which its sampled loop
keeps the 6 dB gain margin the policy uses for its default rho (``docs/design.md``, erratum 8):
5 ms for 0.3, 0.5 ms for 0.1 and 0.2 ms for 0.05 (the physics step is the control period, or
1 ms when the period is longer).

Writes per rho ``rho{r}_positions.png`` (Figs. 2, 5), ``rho{r}_velocities.png`` (Figs. 3, 6),
``rho{r}_wrench.png`` (Figs. 4, 7), ``rho{r}_forces.png`` (Figs. 8, 9), and ``summary.json``
(P, eigenvalues and which printed ones match, the wrench matrices, the metrics of ``docs/design.md``,
forces, coordination statistics, the sampling limits, and ``law_checks``: the right and wrong
adaptation sign, erratum 4, and the protected and unprotected law under ``f_max = 30 N`` on the
paper task at 10 ms with the default rho).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import CoopPushCore, make_config, wrap_angle

from . import hinf, sampled
from .hinf import PAPER_EIGENVALUES, PAPER_P, PAPER_RHOS, hinf_design
from .policy import make_policy

CANDIDATE_PERIODS = (0.01, 0.005, 0.002, 0.001, 0.0005, 0.0002, 0.0001)
STEADY_AFTER = 6.0  # s: "steady" statistics and the tracking threshold use t >= 6 s

__all__ = ["add_arguments", "run", "reproduction_period", "simulate", "CANDIDATE_PERIODS"]


def reproduction_period(rho: float, eta: float = hinf.DEFAULT_ETA,
                        margin: float = hinf.DEFAULT_GAIN_MARGIN) -> float:
    """The longest period in :data:`CANDIDATE_PERIODS` at which ``rho`` keeps gain margin
    ``margin`` (:func:`baselines.sampled.is_sampled_stable`)."""
    d = hinf_design(rho)
    for h in CANDIDATE_PERIODS:
        if sampled.is_sampled_stable(d, h, margin, eta):
            return h
    raise ValueError(f"rho={rho}: no candidate period keeps gain margin {margin}")


def _physics_dt(h: float) -> float:
    return h if h <= 0.001 else h / round(h / 0.001)


def simulate(rho: float, seconds: float, control_dt: float, seed: int = 0, preset: str = "paper",
             policy: str = "baseline", **policy_kw: Any) -> dict[str, Any]:
    """Run the paper task for ``seconds`` at ``control_dt`` and return the time series
    (``t, q, v, qd, dqd, wrench, forces, theta_norm, reachable, reward``) and the policy."""
    cfg = make_config(task="paper", preset=preset, f_max=None, action_mode="force",
                      termination=None, control_dt=control_dt,
                      physics_dt=_physics_dt(control_dt), max_cycles=10**9)
    core = CoopPushCore(1, config=cfg)
    obs = core.reset(seed=seed)
    pol = make_policy(policy, cfg, 1, core=core, rho=rho, **policy_kw)
    pol.reset()
    n = int(round(seconds / control_dt))
    N = cfg.n_fingers
    rec = {k: np.zeros((n + 1, 3)) for k in ("q", "v", "qd", "dqd")}
    rec["t"] = np.zeros(n + 1)
    rec["wrench"] = np.zeros((n, 3))
    rec["forces"] = np.zeros((n, N, 2))
    rec["theta_norm"] = np.zeros(n)
    rec["reachable"] = np.ones(n, dtype=bool)
    rec["reward"] = np.zeros(n)
    qd, dqd, _ = core.reference()
    rec["q"][0], rec["v"][0], rec["qd"][0], rec["dqd"][0] = core.q[0], core.v[0], qd[0], dqd[0]
    t0 = time.perf_counter()
    for k in range(n):
        a = pol.act_batch(obs, core.state())
        obs, r, _, _, _ = core.step(a)
        qd, dqd, _ = core.reference()
        rec["t"][k + 1] = core.t[0]
        rec["q"][k + 1], rec["v"][k + 1] = core.q[0], core.v[0]
        rec["qd"][k + 1], rec["dqd"][k + 1] = qd[0], dqd[0]
        rec["wrench"][k] = pol.last_wrench[0]
        rec["forces"][k] = core.forces[0]
        rec["theta_norm"][k] = np.linalg.norm(pol.controller.theta[0])
        rec["reachable"][k] = bool(np.asarray(pol.last_result.reachable)[0])
        rec["reward"][k] = r[0]
    rec["wall_time"] = time.perf_counter() - t0
    rec["policy"] = pol
    rec["config"] = cfg
    return rec


def metrics(rec: dict[str, Any]) -> dict[str, float]:
    """The metrics of ``docs/design.md`` over the control steps (after each step), plus steady-state values."""
    q, qd, t = rec["q"][1:], rec["qd"][1:], rec["t"][1:]
    ep = np.hypot(q[:, 0] - qd[:, 0], q[:, 1] - qd[:, 1])
    eth = wrap_angle(q[:, 2] - qd[:, 2])
    fn = rec["forces"][..., 0]
    max_fn = fn.max(axis=1)
    steady = t >= STEADY_AFTER
    pol = rec["policy"]
    st = pol.stats
    return {
        "rms_pos_err": float(np.sqrt(np.mean(ep**2))),
        "rms_theta_err": float(np.sqrt(np.mean(eth**2))),
        "mean_max_normal": float(max_fn.mean()),
        "peak_normal": float(max_fn.max()),
        "final_pos_err": float(ep[-1]),
        "final_theta_err": float(abs(eth[-1])),
        "success": bool(ep[-1] < 0.01 and abs(eth[-1]) < 0.05),
        "return": float(rec["reward"].sum()),
        "steady_rms_pos_err": float(np.sqrt(np.mean(ep[steady] ** 2))) if steady.any() else None,
        "steady_max_pos_err": float(ep[steady].max()) if steady.any() else None,
        "steady_rms_theta_err": float(np.sqrt(np.mean(eth[steady] ** 2))) if steady.any() else None,
        "steady_max_theta_err": float(np.abs(eth[steady]).max()) if steady.any() else None,
        "steady_mean_max_normal": float(max_fn[steady].mean()) if steady.any() else None,
        "steady_peak_normal": float(max_fn[steady].max()) if steady.any() else None,
        "peak_normal_time": float(t[int(np.argmax(max_fn))]),
        "final_theta_weight_norm": float(rec["theta_norm"][-1]),
        "coordination": {
            "solves": int(st["solves"]),
            "fraction_unreachable": float(st["unreachable"] / max(st["solves"], 1)),
            "time_per_solve_us": float(1e6 * st["solve_time"] / max(st["calls"], 1)),
        },
        "wall_time_s": float(rec["wall_time"]),
    }


def _figures(rec: dict[str, Any], rho: float, out: Path, plt) -> dict[str, str]:
    t, q, v, qd, dqd = rec["t"], rec["q"], rec["v"], rec["qd"], rec["dqd"]
    h = rec["config"].control_dt
    tag = f"rho{rho:g}"
    sub = f"rho = {rho:g}, control period {h * 1e3:g} ms, preset 'paper'"
    names = {}
    labels = (("X (m)", "Y (m)", "theta (rad)"), ("Xdot (m/s)", "Ydot (m/s)", "thetadot (rad/s)"))
    for kind, (act, ref), lab, fig_no in (("positions", (q, qd), labels[0], "2/5"),
                                          ("velocities", (v, dqd), labels[1], "3/6")):
        fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
        for i, ax in enumerate(axes):
            ax.plot(t, ref[:, i], "k--", lw=1.2, label="reference")
            ax.plot(t, act[:, i], "C0", lw=1.4, label="object")
            ax.set_ylabel(lab[i])
            ax.grid(alpha=0.3)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("t (s)")
        fig.suptitle(f"H-inf tracking of {kind} (paper Fig. {fig_no})\n{sub}", fontsize=10)
        fig.tight_layout()
        p = out / f"{tag}_{kind}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        names[kind] = p.name
    tc = t[:-1]
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    for i, (ax, lab) in enumerate(zip(axes, ("F_OX (N)", "F_OY (N)", "T_O (N m)"))):
        ax.plot(tc, rec["wrench"][:, i], "C1", lw=1.2)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"Generalized forces u_bar(t), world frame (paper Fig. 4/7)\n{sub}", fontsize=10)
    fig.tight_layout()
    p = out / f"{tag}_wrench.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    names["wrench"] = p.name
    f = rec["forces"]
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for i in range(f.shape[1]):
        axes[0].plot(tc, f[:, i, 0], lw=1.2, label=f"finger {i + 1}")
        axes[1].plot(tc, f[:, i, 1], lw=1.2, label=f"finger {i + 1}")
    axes[0].plot(tc, f[..., 0].max(axis=1), "k:", lw=1.0, label="max_i F_in")
    axes[0].set_ylabel("normal F_in (N)")
    axes[1].set_ylabel("tangential F_it (N)")
    for k, ax in enumerate(axes):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=2)
        mag = np.abs(f[..., k]).max(axis=1)
        peak = float(mag.max())
        lim = 1.5 * float(np.percentile(mag, 99)) + 1.0
        if peak > lim:  # the initial transient: keep the steady forces readable
            ax.set_ylim((0.0 if k == 0 else -lim), lim)
            ax.text(0.01, 0.95, f"off scale: |F| peaks at {peak:.0f} N at t = "
                    f"{tc[int(np.argmax(mag))]:.3f} s", transform=ax.transAxes, fontsize=8,
                    va="top")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"Force coordination, minimax LP (paper Fig. 8/9)\n{sub}", fontsize=10)
    fig.tight_layout()
    p = out / f"{tag}_forces.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    names["forces"] = p.name
    return names


def _cplx(z) -> list[list[float]]:
    return [[round(float(np.real(x)), 6), round(float(np.imag(x)), 6)] for x in z]


def _errata_checks(cfg) -> dict[str, Any]:
    """Numerical checks behind errata 1, 3, 6, 7 and 8 of ``docs/design.md``."""
    from coop_env.geometry import PAPER_PRINTED_W
    d = hinf_design(0.3)
    nominal = d.nominal_eigenvalues
    matches = []
    for z in PAPER_EIGENVALUES:
        dist = np.min(np.abs(nominal - z))
        matches.append({"printed": [float(z.real), float(z.imag)], "matches": bool(dist < 1e-3),
                        "nearest_computed": _cplx([nominal[np.argmin(np.abs(nominal - z))]])[0]})
    W = np.asarray(cfg.grasp.W)
    Wp = np.concatenate(list(PAPER_PRINTED_W), axis=1)
    w_match = (np.abs(W - Wp) <= 6e-4).tolist()
    # erratum 3: the printed neuron formula is constant in q2
    j = np.arange(1, 18)
    q2 = np.linspace(-2, 2, 5)[:, None]
    a = q2 - 4 + 0.5 * (j - 1)
    b = q2 + 4 - 0.5 * (j - 1)
    printed = (np.exp(a) - np.exp(b)) / (np.exp(a) + np.exp(b))
    return {
        "P_matches_printed_4dp": bool(np.abs(d.P - PAPER_P).max() < 5e-5),
        "P_max_abs_diff": float(np.abs(d.P - PAPER_P).max()),
        "P_is_lyapunov_solution": bool(np.abs(d.P @ d.A + d.A.T @ d.P + d.Q).max() < 1e-8),
        "P_independent_of_rho": bool(all(np.allclose(hinf_design(r).P, d.P) for r in PAPER_RHOS)),
        "nominal_eigenvalues_computed": _cplx(nominal),
        "printed_eigenvalue_matches": matches,
        "W_computed": np.round(W, 4).tolist(),
        "W_printed": Wp.tolist(),
        "W_entry_matches_printed": w_match,
        "printed_neuron_constant_in_q2": bool(np.ptp(printed, axis=0).max() < 1e-12),
        "max_stable_period_ms_no_margin": {f"{r:g}": 1e3 * sampled.max_stable_period(r)
                                           for r in PAPER_RHOS},
        "max_stable_period_ms_6dB": {f"{r:g}": 1e3 * sampled.max_stable_period(r, 2.0)
                                     for r in PAPER_RHOS},
        "fast_pole_per_rho": {f"{r:g}": float(np.min(hinf_design(r).closed_loop_eigenvalues.real))
                              for r in PAPER_RHOS},
    }


def _law_checks(seconds: float, seed: int) -> dict[str, Any]:
    """Erratum 4 (adaptation sign) and the anti-windup (``docs/design.md``) on the paper task at 10 ms with
    the default rho: steady errors and weight norms of the right/wrong sign and of the
    protected/unprotected law under ``f_max = 30 N``."""
    out: dict[str, Any] = {}

    def episode(policy_kw, **cfg_kw):
        cfg = make_config(task="paper", preset="paper", termination=None, max_cycles=10**9,
                          **cfg_kw)
        core = CoopPushCore(1, config=cfg)
        obs = core.reset(seed=seed)
        pol = make_policy("baseline", cfg, 1, **policy_kw)
        ep, eth, th = [], [], []
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)  # the wrong sign overflows
            for _ in range(int(round(seconds / cfg.control_dt))):
                obs, *_ = core.step(pol.act_batch(obs, core.state()))
                qd = core.reference()[0]
                ep.append(np.hypot(*(core.q[0, :2] - qd[0, :2])))
                eth.append(abs(core.q[0, 2] - qd[0, 2]))  # unwrapped
                th.append(np.linalg.norm(pol.controller.theta[0]))
        k = int(len(ep) * 0.6)

        def num(x):
            x = float(np.nanmax(x)) if np.any(np.isfinite(x)) else float("nan")
            return x if np.isfinite(x) else None
        return {"rho": pol.rho, "control_dt": cfg.control_dt, "seconds": seconds,
                "late_max_pos_err": num(ep[k:]),
                "max_abs_theta_err_unwrapped": num(eth),
                "max_weight_norm": num(th),
                "diverged": bool(not np.all(np.isfinite(ep)) or np.nanmax(ep) > 100.0),
                "fraction_unreachable": float(pol.stats["unreachable"] / pol.stats["solves"])}

    free = dict(f_max=None, action_mode="force")
    out["adaptation_sign_plus"] = episode({}, **free)
    out["adaptation_sign_minus"] = episode({"adaptation_sign": -1.0}, **free)
    out["f_max_30_protected"] = episode({}, f_max=30.0)
    out["f_max_30_unprotected"] = episode({"anti_windup": False}, f_max=30.0)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--seconds", type=float, default=15.0,
                        help="simulated seconds per rho (default 15)")
    parser.add_argument("--rho", type=float, nargs="+", default=list(PAPER_RHOS),
                        help="attenuation levels (default 0.3 0.1 0.05)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the 'paper' friction draw")
    parser.add_argument("--eta", type=float, default=hinf.DEFAULT_ETA, help="adaptation gain")
    parser.add_argument("--quick", action="store_true",
                        help="0.5 s per rho (tests); figures and summary as usual")


def run(args: argparse.Namespace) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seconds = 0.5 if args.quick else float(args.seconds)
    if not seconds > 0:
        raise ValueError(f"--seconds must be positive, got {seconds}")
    base_cfg = make_config(task="paper", preset="paper", f_max=None, action_mode="force",
                           termination=None)
    summary: dict[str, Any] = {
        "setup": {"task": "paper", "preset": "paper", "n_fingers": base_cfg.n_fingers,
                  "f_max": None, "action_mode": "force", "termination": None,
                  "seconds": seconds, "seed": args.seed, "eta": args.eta,
                  "gain_margin_for_period": hinf.DEFAULT_GAIN_MARGIN,
                  "steady_after_s": STEADY_AFTER, "mass": base_cfg.body.mass,
                  "inertia": base_cfg.body.inertia},
        "P": np.round(hinf_design(0.3).P, 6).tolist(),
        "errata": _errata_checks(base_cfg),
        "runs": {},
    }
    t_all = time.perf_counter()
    # compile the coordination kernels first so the solve timings are steady-state
    from . import coordination
    G = np.asarray(base_cfg.grasp.W)[None]
    for fn in (coordination.minimax_distribution, coordination.qp_distribution):
        fn(G, np.array([[1.0, 0.5, 0.01]]), base_cfg.mu_f, None)
        fn(G, np.array([[1.0, 0.5, 0.01]]), base_cfg.mu_f, 30.0)
    summary["law_checks"] = _law_checks(min(15.0, max(seconds, 1.0)), args.seed)
    for rho in args.rho:
        h = reproduction_period(rho, args.eta)
        rec = simulate(rho, seconds, h, seed=args.seed, eta=args.eta)
        d = rec["policy"].design
        m = metrics(rec)
        figs = _figures(rec, rho, out, plt)
        summary["runs"][f"{rho:g}"] = {
            "rho": rho, "control_dt": h, "physics_dt": rec["config"].physics_dt,
            "steps": len(rec["wrench"]),
            "gain_margin": sampled.gain_margin(d, h, args.eta),
            "max_stable_period_ms": 1e3 * sampled.max_stable_period(rho, 1.0, args.eta),
            "closed_loop_eigenvalues": _cplx(d.closed_loop_eigenvalues),
            "sampled_spectral_radius": sampled.sampled_spectral_radius(d, h, 1.0, args.eta),
            "metrics": m, "figures": figs,
        }
        print(f"rho={rho:g} h={h * 1e3:g} ms: rms_pos_err={m['rms_pos_err']:.4f} m "
              f"steady={m['steady_rms_pos_err']} rms_theta_err={m['rms_theta_err']:.4f} "
              f"peak_normal={m['peak_normal']:.1f} N ({m['wall_time_s']:.1f} s)")
    summary["wall_time_s"] = time.perf_counter() - t_all
    with open(out / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=2)
    print(f"wrote {out / 'summary.json'}")
    return 0
