"""Independent integration of the paper's closed loops, written from the paper's equations.

Shares no code with the FMUs (nor with armfmu.master): the arm eq. (24), the high-gain
observer eq. (22), OFTC eq. (23) and FIDC eq. (25) of the paper ("Trajectory Tracking Control
of Robot Based On High-Gain Observer"; the equations as used here are listed in
src/models/*.html, shipped as each FMU's documentation/index.html, and docs/results.md) are
re-typed here and integrated with scipy. Only the numbers come from where the FMUs get theirs
(armfmu.scenarios): the arm's true parameters and initial state are TwoLinkArm's declared start
values, each controller's gains and nominal model its preset over its model's start values, and
the reference is ``scenarios.sine_reference``. Two forms:

* ``continuous(...)``: the continuous-time loop (controller and observer evaluated at every
  instant), one ``scipy.integrate.solve_ivp`` (LSODA) call over the whole horizon.
* ``sampled(...)``: the sampled-data loop that a Gauss–Seidel co-simulation is: at
  t_k = k h the controller reads q(t_k) (and q̇(t_k) for FIDC), computes τ_k, and holds it
  over [t_k, t_k + h]; the plant (with the disturbance in continuous time) and the observer
  (with q(t_k) and τ_k held) are integrated over the step by ``scipy.integrate.odeint``.

Where the solvers need it, sgn is regularised: Coulomb friction fc·sgn(q̇) in the plant
(and F0(p̂2) in the observer variant) becomes fc·tanh(q̇/δ). ``delta=None`` keeps the exact
sgn (fine for LSODA in the sampled loop only with care; the tests use δ = 1e-4 and 1e-5 rad/s
and show that the metrics do not depend on it). sig^α(x) = sgn(x)|x|^α is continuous and is
never regularised; in the sampled loop τ is held, so it never enters the ODE.

Usage: python -m armfmu.verify [--sampled-stop T] [--continuous-stop T] [--out DIR]
(compares with the FMUs; armfmu.experiment runs it as part of the main job)
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import odeint, solve_ivp

from . import scenarios
from .paths import PLANT


def _vector(values: dict, name: str, n: int) -> tuple:
    """(values["name[1]"], ..., values["name[n]"])."""
    return tuple(values[f"{name}[{i}]"] for i in range(1, n + 1))


# --- the arm: TwoLinkArm's declared start values (the paper's section 4) --------------------------
_ARM = scenarios.declared_start_values(PLANT)
P_TRUE, FV_TRUE, FC_TRUE = _vector(_ARM, "p", 4), _vector(_ARM, "fv", 2), _vector(_ARM, "fc", 2)
DIST_AMP, DIST_FREQ = _vector(_ARM, "dist_amp", 2), _ARM["dist_freq"]
Q0, QD0 = _vector(_ARM, "q0", 2), _vector(_ARM, "qd0", 2)


def _config(preset: str) -> dict:
    """What the re-typed law needs of a controller preset: the law, per-joint gains Kp, Kd, alpha1,
    the nominal model (p_nom, fv_nom, fc_nom), and for OFTC the observer (h1, h2, eps, observer_friction)."""
    pre = scenarios.preset(preset)
    v = dict(scenarios.declared_start_values(pre.model), **pre.parameters)
    cfg = dict(law="oftc" if pre.model == "OftcController" else "fidc", kp=_vector(v, "Kp", 2),
               kd=_vector(v, "Kd", 2), alpha1=v["alpha1"], p_nom=_vector(v, "p_nom", 4),
               fv_nom=_vector(v, "fv_nom", 2), fc_nom=_vector(v, "fc_nom", 2))
    if cfg["law"] == "oftc":
        if v["law"] != 0 or v["friction_compensation"]:
            raise ValueError(f"{preset}: not the paper's law (law 0, no friction compensation)")
        cfg.update(h1=v["h1"], h2=v["h2"], eps=v["epsilon"], obs_friction=v["observer_friction"])
    return cfg


# the paper's three controllers, by preset name
CONFIGS = {name: _config(name) for name in ("oftc", "oftc_friction", "fidc")}


def _math_sin_cos(x):
    return math.sin(x), math.cos(x)


def _sig(x, a):
    return math.copysign(abs(x) ** a, x) if x != 0.0 else 0.0


def _sgn_exact(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _make_sgn(delta):
    if delta is None:
        return _sgn_exact
    inv = 1.0 / delta
    return lambda x: math.tanh(x * inv)


def _inertia(p, q2):
    """m11, m12, m22, b of eq. (24)."""
    s, c = math.sin(q2), math.cos(q2)
    k = p[2] * c - p[3] * s
    return p[0] + p[1] + 2.0 * k, p[1] + k, p[1], p[2] * s + p[3] * c


def _solve(m11, m12, m22, r1, r2):
    d = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / d, (m11 * r2 - m12 * r1) / d


def _ref(t):
    """The reference at a scalar t (math's sin and cos: the right-hand side needs speed, not bits)."""
    return scenarios.sine_reference(t, sin_cos=_math_sin_cos)


def torque(cfg, t, q1, q2, v1, v2):
    """τ of eq. (23) (OFTC; v = p̂2) or eq. (25) (FIDC; v = measured q̇)."""
    r, rd, rdd = _ref(t)
    a1 = cfg["alpha1"]
    a2 = 2.0 * a1 / (a1 + 1.0)
    kp, kd = cfg["kp"], cfg["kd"]
    m11, m12, m22, b = _inertia(cfg["p_nom"], q2)
    e1, e2 = q1 - r, q2 - r
    ed1, ed2 = v1 - rd, v2 - rd
    if cfg["law"] == "oftc":
        # -Kp sig(e) - Kd sig(ê2) + M0 q̈d + C0(q, q̇d) q̇d
        c1, c2 = -b * rd * (2.0 * rd + rd), b * rd * rd
        t1 = -kp[0] * _sig(e1, a1) - kd[0] * _sig(ed1, a2) + m11 * rdd + m12 * rdd + c1
        t2 = -kp[1] * _sig(e2, a1) - kd[1] * _sig(ed2, a2) + m12 * rdd + m22 * rdd + c2
        return t1, t2
    # FIDC: M0 [q̈d - Kp sig(e) - Kd sig(ė)] + C0(q, q̇) q̇ + F0(q̇)  (F0 with the exact sgn:
    # evaluated at sample instants only in the sampled loop)
    u1 = rdd - kp[0] * _sig(e1, a1) - kd[0] * _sig(ed1, a2)
    u2 = rdd - kp[1] * _sig(e2, a1) - kd[1] * _sig(ed2, a2)
    c1, c2 = -b * v2 * (2.0 * v1 + v2), b * v1 * v1
    fv, fc = cfg["fv_nom"], cfg["fc_nom"]
    f1 = fv[0] * v1 + fc[0] * cfg["_sgn_ctl"](v1)
    f2 = fv[1] * v2 + fc[1] * cfg["_sgn_ctl"](v2)
    return m11 * u1 + m12 * u2 + c1 + f1, m12 * u1 + m22 * u2 + c2 + f2


def plant_acc(t, q2, v1, v2, tau1, tau2, sgn):
    """q̈ of eq. (24): M q̈ = τ + τd - C q̇ - F(q̇)."""
    m11, m12, m22, b = _inertia(P_TRUE, q2)
    d = math.sin(DIST_FREQ * t)
    r1 = tau1 + DIST_AMP[0] * d + b * v2 * (2.0 * v1 + v2) - FV_TRUE[0] * v1 - FC_TRUE[0] * sgn(v1)
    r2 = tau2 + DIST_AMP[1] * d - b * v1 * v1 - FV_TRUE[1] * v2 - FC_TRUE[1] * sgn(v2)
    return _solve(m11, m12, m22, r1, r2)


def observer_rhs(cfg, qm1, qm2, tau1, tau2, h1v, h2v, hd1, hd2, sgn):
    """eq. (22) with measured q = qm, estimates p̂1 = h, p̂2 = hd."""
    k1, k2 = cfg["h1"] / cfg["eps"], cfg["h2"] / cfg["eps"] ** 2
    m11, m12, m22, b = _inertia(cfg["p_nom"], qm2)
    r1 = tau1 + b * hd2 * (2.0 * hd1 + hd2)
    r2 = tau2 - b * hd1 * hd1
    if cfg["obs_friction"]:
        fv, fc = cfg["fv_nom"], cfg["fc_nom"]
        r1 -= fv[0] * hd1 + fc[0] * sgn(hd1)
        r2 -= fv[1] * hd2 + fc[1] * sgn(hd2)
    a1, a2 = _solve(m11, m12, m22, r1, r2)
    e1, e2 = qm1 - h1v, qm2 - h2v
    return hd1 + k1 * e1, hd2 + k1 * e2, a1 + k2 * e1, a2 + k2 * e2


def _initial_state():
    """[q, qd, q_hat, qd_hat] at t = 0: the arm's declared initial state, the observer at (q0, 0)."""
    return [Q0[0], Q0[1], QD0[0], QD0[1], Q0[0], Q0[1], 0.0, 0.0]


def _cfg(controller, delta):
    cfg = dict(CONFIGS[controller])
    cfg["_sgn_ctl"] = _sgn_exact
    return cfg


class Run:
    """Recorded signals on the grid t_k (like a co-simulation Result): q, qd, q_hat, qd_hat
    (n+1, 2); tau (n, 2) = τ(t_k) (held over the step in the sampled loop)."""

    def __init__(self, controller, kind, t, q, qd, tau, q_hat, qd_hat, wall):
        self.controller, self.kind = controller, kind
        self.t, self.q, self.qd, self.tau = t, q, qd, tau
        self.q_hat, self.qd_hat = q_hat, qd_hat
        self.wall_time = wall
        self.q_ref = scenarios.paper_reference(t)[0]

    @property
    def e(self):
        return self.q - self.q_ref


def continuous(controller, stop=2.0, step=5e-5, delta=1e-4, rtol=1e-9, atol=1e-11, method="LSODA"):
    """Continuous-time closed loop, reported on the grid t_k = k·step."""
    cfg = _cfg(controller, delta)
    sgn = _make_sgn(delta)
    cfg["_sgn_ctl"] = sgn  # FIDC's F0(q̇) is inside the ODE here
    oftc = cfg["law"] == "oftc"

    def f(t, y):
        q1, q2, v1, v2, h1v, h2v, hd1, hd2 = y
        if oftc:
            tau1, tau2 = torque(cfg, t, q1, q2, hd1, hd2)
            o = observer_rhs(cfg, q1, q2, tau1, tau2, h1v, h2v, hd1, hd2, sgn)
        else:
            tau1, tau2 = torque(cfg, t, q1, q2, v1, v2)
            o = (0.0, 0.0, 0.0, 0.0)
        a1, a2 = plant_acc(t, q2, v1, v2, tau1, tau2, sgn)
        return [v1, v2, a1, a2, o[0], o[1], o[2], o[3]]

    n = int(round(stop / step))
    t = step * np.arange(n + 1)
    t[-1] = stop
    y0 = _initial_state()
    w0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, stop), y0, method=method, t_eval=t, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    y = sol.y.T
    tau = np.array([torque(cfg, tk, *(yk[0:2]), *((yk[6:8]) if oftc else (yk[2:4]))) for tk, yk in zip(t[:-1], y[:-1])])
    return Run(controller, "continuous", t, y[:, 0:2], y[:, 2:4], tau,
               y[:, 4:6] if oftc else None, y[:, 6:8] if oftc else None, time.perf_counter() - w0)


def sampled(controller, stop=2.0, step=5e-5, delta=1e-4, rtol=1e-9, atol=1e-11):
    """Sampled-data loop (zero-order hold of τ, observer fed the held q(t_k) and τ_k)."""
    cfg = _cfg(controller, delta)
    sgn = _make_sgn(delta)
    oftc = cfg["law"] == "oftc"

    def f(y, t, tau1, tau2, qm1, qm2):
        q1, q2, v1, v2, h1v, h2v, hd1, hd2 = y
        a1, a2 = plant_acc(t, q2, v1, v2, tau1, tau2, sgn)
        if oftc:
            o = observer_rhs(cfg, qm1, qm2, tau1, tau2, h1v, h2v, hd1, hd2, sgn)
        else:
            o = (0.0, 0.0, 0.0, 0.0)
        return [v1, v2, a1, a2, o[0], o[1], o[2], o[3]]

    n = int(round(stop / step))
    t = step * np.arange(n + 1)
    t[-1] = stop
    y = np.empty((n + 1, 8))
    tau = np.empty((n, 2))
    y[0] = _initial_state()
    w0 = time.perf_counter()
    yk = y[0].tolist()
    for k in range(n):
        tk = float(t[k])
        q1, q2, v1, v2 = yk[0], yk[1], yk[2], yk[3]
        if oftc:
            t1, t2 = torque(cfg, tk, q1, q2, yk[6], yk[7])
        else:
            t1, t2 = torque(cfg, tk, q1, q2, v1, v2)
        tau[k] = (t1, t2)
        out = odeint(f, yk, [tk, float(t[k + 1])], args=(t1, t2, q1, q2), rtol=rtol, atol=atol,
                     full_output=False)
        yk = out[1].tolist()
        if not all(math.isfinite(x) for x in yk):
            raise RuntimeError(f"sampled loop not finite at t = {tk}")
        y[k + 1] = yk
    return Run(controller, f"sampled {step:g} s", t, y[:, 0:2], y[:, 2:4], tau,
               y[:, 4:6] if oftc else None, y[:, 6:8] if oftc else None, time.perf_counter() - w0)


def _rms(x):
    return np.sqrt(np.mean(np.square(x), axis=0))


def metrics(run, ss_start=2.0, obs_start=0.5):
    """The table's metrics, computed here from their definitions (docs/results.md):
    RMS e over [0, T] and [ss_start, T], max |e| over [ss_start, T], peak and RMS of τ,
    RMS(q̇ - q̂̇) over [obs_start, T]."""
    t, e = run.t, run.e
    w_ss = t >= ss_start - 1e-9
    out = {
        "rms_e_0_10": _rms(e).tolist(),
        "rms_e_2_10": _rms(e[w_ss]).tolist(),
        "max_abs_e_2_10": np.max(np.abs(e[w_ss]), axis=0).tolist(),
        "peak_abs_tau": np.max(np.abs(run.tau), axis=0).tolist(),
        "rms_tau": _rms(run.tau).tolist(),
        "rms_obs_qd_err": None,
    }
    if run.qd_hat is not None:
        w = t >= obs_start - 1e-9
        out["rms_obs_qd_err"] = _rms((run.qd - run.qd_hat)[w]).tolist()
    return out


def compare(a, b):
    """Largest relative difference per metric between two metric dicts."""
    out = {}
    for k, va in a.items():
        vb = b.get(k)
        if va is None or vb is None:
            continue
        out[k] = max(abs(x - y) / max(abs(y), 1e-300) for x, y in zip(va, vb))
    return out


CHECKPOINTS = [0.0, 0.05, 0.25, 0.5, 1.0, 1.5, 1.99]  # s


def units(sampled_stop=2.0, continuous_stop=10.0):
    """The comparisons of ``verification``, in order: (controller, loop, stop)."""
    return [(c, kind, stop) for c in CONFIGS
            for kind, stop in (("sampled", sampled_stop), ("continuous", continuous_stop))]


def verify_one(c, kind, stop, fmu_dir=None, step=5e-5, delta=1e-4):
    """One comparison (a row of ``verification``); independent of the others, so that the main
    job can run them in parallel (armfmu.study's cluster)."""
    from .master import run_closed_loop

    fn, ss, cks = ((sampled, 1.0, CHECKPOINTS) if kind == "sampled"
                   else (continuous, 2.0, [t for t in CHECKPOINTS if t >= 0.25]))
    if fmu_dir is None:
        from .paths import SHIPPED

        fmu_dir = SHIPPED.get("fmu_dir")  # on a study worker: the shipped FMUs
    r = run_closed_loop(c, step=step, stop=stop, fmu_dir=fmu_dir)
    ind = fn(c, stop=stop, step=step, delta=delta)
    k = [int(round(t / step)) for t in cks]
    m_ind, m_fmu = metrics(ind, ss_start=ss), metrics(r, ss_start=ss)
    diffs = compare(m_ind, m_fmu)
    return {"controller": c, "loop": kind, "stop_s": stop, "steady_window_s": [ss, stop],
            "checkpoints_s": cks, "delta": delta,
            "max_abs_dq_rad": float(np.max(np.abs(ind.q[k] - r.q[k]))),
            "max_abs_dtau_Nm": float(np.max(np.abs(ind.tau[k] - r.tau[k]))),
            "max_rel_metric_diff": max(diffs.values()), "rel_metric_diff": diffs,
            "independent_wall_s": ind.wall_time}


def verification(fmu_dir=None, step=5e-5, sampled_stop=2.0, continuous_stop=10.0, delta=1e-4, log=None):
    """Both comparisons for the paper's three controllers; returns one dict per (controller,
    loop): the largest relative metric difference (and per metric), the largest |Δq| and |Δτ|
    at the checkpoints (t >= 0.25 s for the continuous loop), wall times."""
    out = []
    for c, kind, stop in units(sampled_stop, continuous_stop):
        row = verify_one(c, kind, stop, fmu_dir=fmu_dir, step=step, delta=delta)
        out.append(row)
        if log:
            log(f"{c} {kind}: max rel. metric diff {row['max_rel_metric_diff']:.1e}")
    return out


def verification_table(rows):
    head = (f"{'controller':14s} {'loop':10s} {'horizon':>7s} {'max|dq| [rad]':>14s} {'max|dtau| [N.m]':>16s} "
            f"{'max rel. metric diff':>21s}  (worst metric)")
    lines = [head, "-" * len(head)]
    for r in rows:
        worst = max(r["rel_metric_diff"], key=r["rel_metric_diff"].get)
        lines.append(f"{r['controller']:14s} {r['loop']:10s} {r['stop_s']:6g}s {r['max_abs_dq_rad']:14.1e} "
                     f"{r['max_abs_dtau_Nm']:16.1e} {r['max_rel_metric_diff']:21.1e}  ({worst})")
    return "\n".join(lines)


def main(argv=None):
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(description="compare the FMU co-simulation with an independent integration")
    ap.add_argument("--sampled-stop", type=float, default=2.0)
    ap.add_argument("--continuous-stop", type=float, default=10.0)
    ap.add_argument("--step", type=float, default=5e-5)
    ap.add_argument("--fmu-dir", default=None)
    ap.add_argument("--out", default=None, help="write verification.json into this folder")
    args = ap.parse_args(argv)
    rows = verification(args.fmu_dir, args.step, args.sampled_stop, args.continuous_stop)
    print(verification_table(rows))
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "verification.json").write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
