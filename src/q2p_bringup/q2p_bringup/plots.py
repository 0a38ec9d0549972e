"""PNG figures like the paper's: target dashed, platform solid; motors; 3-D tracks; tracking error.

Axes are shown as north, east and altitude (up), in metres and seconds after the first platform
sample; the data stay NED until this last step.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from q2p_msgs_py import frames  # noqa: E402

from . import metrics  # noqa: E402

_AXES = ("north [m]", "east [m]", "altitude [m]")
_VEL_AXES = ("v north [m/s]", "v east [m/s]", "v up [m/s]")
_TO_DISPLAY = np.array([1.0, 1.0, -1.0])  # NED -> north, east, up


def _seconds(t_ns, t0_ns) -> np.ndarray:
    return (np.asarray(t_ns, dtype=np.int64) - t0_ns) / metrics.NS_PER_S


def _mark_events(ax, events_s) -> None:
    for t in events_s:
        ax.axvline(t, color="tab:orange", linestyle="-.", linewidth=1.0)


def _three_axes(path, t_target, y_target, t_platform, y_platform, labels, title, events_s):
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for i, ax in enumerate(axes):
        ax.plot(t_target, y_target[:, i], "--", color="tab:blue", label="target (X8)")
        ax.plot(t_platform, y_platform[:, i], "-", color="tab:red", label="platform (quad)")
        ax.set_ylabel(labels[i])
        ax.grid(True, alpha=0.3)
        _mark_events(ax, events_s)
    axes[0].legend(loc="best")
    axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_run(run, out_dir: str | Path, events_s=()) -> list[Path]:
    """Writes positions.png, velocities.png, motors.png, tracks_3d.png, tracking_error.png and, when
    the MPC status carries it, mimicry_margin.png."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if len(run.platform) == 0:
        return written
    t0 = int(run.platform.t_ns[0])
    tp = _seconds(run.platform.t_ns, t0)
    tt = _seconds(run.target.t_ns, t0)
    pos_p = run.platform.x_ned[:, frames.POS] * _TO_DISPLAY
    pos_t = run.target.x_ned[:, frames.POS] * _TO_DISPLAY if len(run.target) else np.zeros((0, 3))

    path = out / "positions.png"
    _three_axes(path, tt, pos_t, tp, pos_p, _AXES, "position", events_s)
    written.append(path)

    path = out / "velocities.png"
    _three_axes(
        path,
        tt,
        metrics.velocities_ned(run.target) * _TO_DISPLAY,
        tp,
        metrics.velocities_ned(run.platform) * _TO_DISPLAY,
        _VEL_AXES,
        "velocity (world)",
        events_s,
    )
    written.append(path)

    path = out / "motors.png"
    fig, ax = plt.subplots(figsize=(8, 4))
    tm = _seconds(run.motor_t_ns, t0)
    for i in range(run.motor_values.shape[1]):
        ax.step(tm, run.motor_values[:, i], where="post", linewidth=1.0, label=f"motor_{i}")
    _mark_events(ax, events_s)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("thrust / T_max")
    ax.set_title("motor commands (applied point)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    path = out / "tracks_3d.png"
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    if len(pos_t):
        ax.plot(pos_t[:, 1], pos_t[:, 0], pos_t[:, 2], "--", color="tab:blue", label="target (X8)")
    ax.plot(pos_p[:, 1], pos_p[:, 0], pos_p[:, 2], "-", color="tab:red", label="platform (quad)")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_zlabel("altitude [m]")
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    path = out / "tracking_error.png"
    err_t, err = metrics.tracking_error(run.platform, run.target)
    fig, ax = plt.subplots(figsize=(8, 4))
    te = _seconds(err_t, t0)
    ax.plot(te, np.linalg.norm(err, axis=1) if len(err) else [], "k-", label="|error|")
    for i, name in enumerate(("north", "east", "down")):
        ax.plot(te, err[:, i] if len(err) else [], linewidth=0.8, label=name)
    _mark_events(ax, events_s)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("platform - target [m]")
    ax.set_title("tracking error")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    margin_path = _plot_margin(run, out / "mimicry_margin.png", t0, te, err, events_s)
    if margin_path is not None:
        written.append(margin_path)
    return written


def _plot_margin(run, path, t0, te, err, events_s):
    """The tracking error above the MPC's mimicry margin and its terms (None: no margin recorded)."""
    from .report import margin_series

    values, stamps = run.statuses.get("mpc", []), run.status_stamps_ns.get("mpc", [])
    tm, margin = margin_series(run)
    if not tm.size:
        return None
    from q2p_mpc_node.margin import COMPONENTS

    fig, (ax_e, ax_m) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    ax_e.plot(te, np.linalg.norm(err, axis=1) if len(err) else [], "k-", label="|error|")
    ax_e.axhline(1.0, color="tab:red", linestyle="--", linewidth=0.8, label="1 m")
    ax_e.set_ylabel("tracking error [m]")
    ax_e.set_yscale("symlog", linthresh=1.0)
    ax_e.legend(loc="best")
    ax_e.set_title("tracking error and mimicry margin")
    for term in COMPONENTS:
        t_c, v_c = metrics.status_series(values, stamps, f"margin_{term}")
        if t_c.size:
            ax_m.step(_seconds(t_c, t0), np.clip(v_c, -1.0, 1.0), where="post", linewidth=0.7, label=term)
    ax_m.step(_seconds(tm, t0), np.clip(margin, -1.0, 1.0), where="post", color="k", linewidth=1.5,
              label="mimicry_margin")
    ax_m.axhline(0.0, color="tab:red", linestyle="--", linewidth=0.8)
    ax_m.set_ylim(-1.05, 1.05)
    ax_m.set_ylabel("margin (clipped to [-1, 1])")
    ax_m.set_xlabel("time [s]")
    ax_m.legend(loc="lower left", ncol=4, fontsize=7)
    for ax in (ax_e, ax_m):
        ax.grid(True, alpha=0.3)
        _mark_events(ax, events_s)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
