"""The paper's Figures 2-5 from closed-loop Results (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

COLORS = {"oftc": "tab:blue", "oftc_friction": "tab:green", "fidc": "tab:red",
          "oftc_tuned": "tab:olive", "oftc_eso": "tab:purple", "oftc_beyond": "tab:orange"}


def figures(results, out: Path, runs):
    """Writes fig2_tracking.png .. fig5_torque.png into ``out`` from ``results[c]`` for c in
    ``runs`` (missing or failed runs are left out); returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [results[c] for c in runs if results.get(c) is not None]
    if not done:
        return []
    files = []
    t_stop = done[0].t[-1]

    def save(fig, name):
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=120)
        plt.close(fig)
        files.append(path)

    # Fig. 2: tracking q vs q_ref
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(done[0].t, done[0].q_ref[:, j], "k--", lw=1.2, label="reference $q_d$")
        for r in done:
            ax.plot(r.t, r.q[:, j], color=COLORS[r.controller], lw=0.9, label=r.label)
        ax.set_ylabel(f"$q_{j + 1}$ [rad]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title("Joint trajectories (Fig. 2)")
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(0, t_stop)
    save(fig, "fig2_tracking.png")

    # Fig. 3: observer velocity error, full run and the first 0.1 s
    oftc = [r for r in done if r.qd_hat is not None]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for j in range(2):
        for row, (t0, t1) in enumerate([(0.0, t_stop), (0.0, min(0.1, t_stop))]):
            ax = axes[row, j]
            for r in oftc:
                w = (r.t >= t0) & (r.t <= t1)
                ax.plot(r.t[w], (r.qd - r.qd_hat)[w, j], color=COLORS[r.controller], lw=0.9, label=r.label)
            ax.set_xlim(t0, t1)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(rf"$\dot q_{j + 1} - \hat{{\dot q}}_{j + 1}$ [rad/s]")
            ax.grid(alpha=0.3)
            ax.set_title(f"joint {j + 1}" + (" (first 0.1 s)" if row else ""))
    if oftc:
        axes[0, 0].legend(fontsize=8)
    fig.suptitle("High-gain observer velocity error (Fig. 3)")
    save(fig, "fig3_velocity_error.png")

    # Fig. 4: tracking error, full run and steady state [2, stop]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for j in range(2):
        for row, t0 in enumerate([0.0, min(2.0, t_stop)]):
            ax = axes[row, j]
            for r in done:
                w = r.t >= t0
                ax.plot(r.t[w], r.e[w, j], color=COLORS[r.controller], lw=0.9, label=r.label)
            ax.set_xlim(t0, t_stop)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"$e_{j + 1} = q_{j + 1} - q_{{d{j + 1}}}$ [rad]")
            ax.grid(alpha=0.3)
            ax.set_title(f"joint {j + 1}" + (f" ({t0:g} s to end)" if row else ""))
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Tracking error (Fig. 4)")
    save(fig, "fig4_tracking_error.png")

    # Fig. 5: control torque, full run and after the initial transient
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for j in range(2):
        for row, t0 in enumerate([0.0, min(0.5, t_stop)]):
            ax = axes[row, j]
            for r in done:
                tt = r.t[:-1]
                w = tt >= t0
                ax.plot(tt[w], r.tau[w, j], color=COLORS[r.controller], lw=0.8, label=r.label)
            ax.set_xlim(t0, t_stop)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(rf"$\tau_{j + 1}$ [N$\cdot$m]")
            ax.grid(alpha=0.3)
            ax.set_title(f"joint {j + 1}" + (f" ({t0:g} s to end)" if row else ""))
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Control torque (Fig. 5)")
    save(fig, "fig5_torque.png")
    return files
