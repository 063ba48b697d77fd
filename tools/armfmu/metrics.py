"""Scalar metrics of a closed-loop run (``armfmu.master.Result``)."""

from __future__ import annotations

import numpy as np



def _window(t, a, b):
    tol = 1e-9 * max(1.0, abs(b))
    return (t >= a - tol) & (t <= b + tol)


def _rms(x, axis=0):
    return np.sqrt(np.mean(np.square(x), axis=axis))


def metrics(result: "armfmu.master.Result") -> dict:  # noqa: F821 (annotation only)
    """Scalar metrics of a closed-loop run (lists are per joint [joint 1, joint 2]).

    rms_e_0_10 / rms_e_2_10: RMS of e = q - q_ref (rad) over [0, stop] / [2, stop];
    max_abs_e_2_10: max |e| over [2, stop] (rad); peak_abs_tau / rms_tau: over the held
    torques (N.m); rms_obs_qd_err: RMS of qd - qd_hat over [0.5, stop] (rad/s), None for
    FIDC; wall_time_s: wall-clock time of the run (s). The window names assume stop = 10 s.
    """
    r = result
    t, e = r.t, r.e
    stop = r.t[-1]
    w_all, w_ss = _window(t, 0.0, stop), _window(t, 2.0, stop)
    out = {
        "controller": r.controller,
        "label": r.label,
        "scheme": r.scheme,
        "step_s": r.step,
        "stop_s": float(stop),
        "rms_e_0_10": _rms(e[w_all]).tolist(),
        "rms_e_2_10": _rms(e[w_ss]).tolist() if w_ss.any() else [None, None],
        "max_abs_e_2_10": np.max(np.abs(e[w_ss]), axis=0).tolist() if w_ss.any() else [None, None],
        "peak_abs_tau": np.max(np.abs(r.tau), axis=0).tolist(),
        "rms_tau": _rms(r.tau).tolist(),
        "rms_obs_qd_err": None,
        "wall_time_s": r.wall_time,
    }
    if r.qd_hat is not None:
        w_obs = _window(t, 0.5, stop)
        out["rms_obs_qd_err"] = _rms((r.qd - r.qd_hat)[w_obs]).tolist() if w_obs.any() else [None, None]
    return out
