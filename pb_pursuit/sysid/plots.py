"""The calibration plot: per fitted axis, the command, the measured response, the FOPDT fit and the
calibrated simulator."""
from __future__ import annotations

from pathlib import Path

from pb_pursuit.common.atomic_write import save_figure
from pb_pursuit.core.calibration import AXES, UNITS, Calibration


def plot_calibration(calibration: Calibration, path: str | Path) -> Path:
    """PNG of each fitted axis: the command, the measured response, the FOPDT fit and the calibrated simulator
    (the replay with its latency added)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if calibration.response is None:
        raise ValueError("plot_calibration needs a Calibration from calibrate() (one read from YAML has no data)")
    response, fits = calibration.response, calibration.axis_fits
    t = response.measured_t - response.t[0]
    fig, axes = plt.subplots(len(fits), 1, figsize=(11, 2.6 * len(fits)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], fits):
        a, fit = AXES.index(name), fits[name]
        ax.step(response.t - response.t[0], response.cmd[:, a], where="post", color="0.6", lw=1, label="command")
        ax.plot(t, response.measured[:, a], color="k", lw=1, label="measured")
        ax.plot(t, fit.fitted, color="tab:orange", lw=1.3,
                label=f"FOPDT: K={fit.gain:.2f}, tau={fit.tau:.3f} s, theta={fit.dead_time:.3f} s, R2={fit.r2:.3f}")
        ax.plot(t + calibration.dead_time[name], calibration.replay[:, a], color="tab:blue", lw=1, ls="--",
                label=f"calibrated simulator (replay, {calibration.dead_time[name]:.3f} s latency added)")
        ax.set_ylabel(f"{name} [{UNITS[name]}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{calibration.log or 'flight log'}, drone {calibration.drone}: measured vs fitted response")
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)
