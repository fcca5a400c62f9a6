"""Figures laid out like the paper's Fig. 4 and Fig. 3."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on CI or servers
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .metrics import col, contact_windows  # noqa: E402

DEG = 180.0 / np.pi


def _shade(ax, windows):
    for t0, t1 in windows:
        ax.axvspan(t0, t1, color="0.85", zorder=0, lw=0)


def fig4(data: np.ndarray, path: Path, title: str) -> Path:
    """Tip angle with y_d and y_r; true and estimated force; tip deflection; voltage."""
    t = col(data, "time")
    windows = contact_windows(data)
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True, constrained_layout=True)
    ax = axes[0]
    ax.plot(t, col(data, "traj.y_d") * DEG, "k--", lw=1, label="$y_d$")
    ax.plot(t, col(data, "imp.y_r") * DEG, "C1", lw=1, label="$y_r$")
    ax.plot(t, col(data, "plant.y") * DEG, "C0", lw=1.2, label="$y$")
    for t0, t1 in windows:
        inw = (t >= t0) & (t <= t1)
        ax.plot(t[inw], col(data, "plant.env_y_e")[inw] * DEG, "C3:", lw=1.5)
    ax.plot([], [], "C3:", label="$y_e$")
    ax.set_ylabel("tip angle [deg]")
    ax.legend(loc="lower left", ncol=4, fontsize=8)
    ax = axes[1]
    if "obs.f_e_hat" in data.dtype.names:
        ax.plot(t, col(data, "obs.f_e_hat"), "C1", lw=0.6, alpha=0.8, label=r"$\hat f_e$ (EKF)")
    ax.plot(t, col(data, "plant.f_e"), "C0", lw=1.4, label="$f_e$ (true)")
    ax.set_ylabel("contact force [N]")
    ax.legend(loc="upper left", fontsize=8)
    ax = axes[2]
    ax.plot(t, col(data, "plant.alpha") * DEG, "C0", lw=0.8)
    ax.set_ylabel(r"tip deflection $\alpha$ [deg]")
    ax = axes[3]
    ax.plot(t, col(data, "plant.u_applied"), "C0", lw=0.8)
    ax.set_ylabel("motor voltage [V]")
    ax.set_xlabel("time [s]")
    for ax in axes:
        _shade(ax, windows)
        ax.grid(alpha=0.3)
    return _save(fig, path, title)


def plant_pulse(data: np.ndarray, path: Path, title: str = "plant pulse response") -> Path:
    t = col(data, "time")
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    axes[0].plot(t, col(data, "plant.u_applied"), "C0")
    axes[0].set_ylabel("voltage [V]")
    axes[1].plot(t, col(data, "plant.theta") * DEG, "C0", label=r"$\theta$")
    axes[1].plot(t, col(data, "plant.y") * DEG, "C1", label="$y$")
    axes[1].set_ylabel("angle [deg]")
    axes[1].legend(fontsize=8)
    axes[2].plot(t, col(data, "plant.alpha") * DEG, "C0")
    axes[2].set_ylabel(r"$\alpha$ [deg]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, path, title)


def _save(fig, path: Path, title: str) -> Path:
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
