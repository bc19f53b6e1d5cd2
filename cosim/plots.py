"""PNG plots in the style of the thesis figures (matplotlib, Agg backend).

- ``states.png``: q, qd, tau scaled by the vectors of (3.23) (q by [q_l,r, 360 deg, 360 deg],
  qd by [qd_l,r, 720 deg/s, 720 deg/s], tau by M_l,r of Table A.1); actual solid, desired
  thin dashed (Figs 5.1, 5.2, 5.4, 5.6);
- ``errors.png``: e_q = q_d - q [deg], e_qd [deg/s], delta u = u - u_d [Nm] (Figs 5.3, 5.5);
- ``tool.png``: the tool attachment point r [m], desired dashed (Fig 5.8);
- ``cartesian_errors.png``: r - r_d [mm] and rd - rd_d [mm/s] (Fig 5.7).

A plot whose signals are missing is skipped; :func:`write_plots` returns the files written.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .limits import Limits
from .metrics import DEG, joint_error


CLIP = 1.5  # scaled plots: y range when a signal leaves it (beyond the limits of Table A.1)


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=True)
    # a fixed title height: the automatic one measures every axis again at each draw (speed)
    matplotlib.rcParams["axes.titley"] = 1.0
    import matplotlib.pyplot as plt

    return plt


def _sig(series, config, key):
    refs = config.get(key)
    if not refs:
        return None
    cols = [series.get(f"{f}.{v}") for f, v in refs]
    if any(c is None for c in cols):
        return None
    return np.column_stack(cols)


def _mark(ax, t_switch, events=()):
    if t_switch is not None:
        ax.axvline(t_switch, color="0.5", lw=0.8, ls=":")
    for te in events:
        ax.axvline(te, color="0.7", lw=0.6, ls="--")


# ---- speed (issue 10): a 10 s run has 10001 samples per line, the figures are 880 px wide.
# Drawing every sample made the plots most of a no-change `cosim run`; min/max decimation
# keeps the envelope of every pixel column, so the image is the same to the eye.
MAX_POINTS = 2400  # per line: about 1.4 min/max pairs per pixel column at 8 in x 110 dpi


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """``(t_k, y_k)`` of a 1-D series with at most ``max_points + 2`` points: the first and
    last sample and the minimum and maximum of each of ``max_points / 2`` equal buckets, in
    time order (a bucket with a NaN keeps its first NaN, so a gap stays a gap)."""
    n = t.size
    if n <= max_points:
        return t, y
    size = -(-n // (max_points // 2))  # samples per bucket
    nb = -(-n // size)
    pad = np.concatenate([y, np.full(nb * size - n, y[-1])]).reshape(nb, size)
    base = np.arange(nb) * size
    idx = np.concatenate([[0, n - 1], base + np.argmin(pad, axis=1), base + np.argmax(pad, axis=1)])
    idx = np.unique(np.minimum(idx, n - 1))
    return t[idx], y[idx]


def _lines(ax, t, y, desired=None, labels=None):
    colors = [f"C{i}" for i in range(10)]
    for i in range(y.shape[1]):
        c = colors[i % 10]
        ax.plot(*decimate(t, y[:, i]), color=c, lw=1.1, label=labels[i] if labels else None)
        if desired is not None:
            ax.plot(*decimate(t, desired[:, i]), color=c, lw=0.6, ls="--")


def _layout(fig) -> None:
    """Fixed margins in inches instead of ``tight_layout``, which draws the whole figure once
    more to measure it (a third of the plotting time): room for the y label and the tick
    labels on the left, the title on top, the time axis at the bottom."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=0.85 / w, right=1 - 0.15 / w, bottom=0.5 / h, top=1 - 0.35 / h,
                        hspace=0.12 * len(fig.axes) / max(h / 2.6, 1))


def _save(fig, path: Path) -> Path:
    """Label the time axis, lay out, write atomically (temp file + rename), close. PNG
    compression level 3 instead of 6: about half the encoding time, files 10 % larger."""
    fig.axes[-1].set_xlabel("t [s]")
    _layout(fig)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110, pil_kwargs={"compress_level": 3})
    tmp.replace(path)
    _mpl().close(fig)
    return path


def write_plots(out: Path, t: np.ndarray, series: Mapping[str, np.ndarray], config: Mapping,
                limits: Limits, *, title: str = "", t_switch: float | None = None) -> list[Path]:
    if t.size < 2:
        return []
    plt = _mpl()
    written: list[Path] = []
    q, qd, tau = (_sig(series, config, k) for k in ("q", "qd", "tau"))
    q_d, qd_d, tau_d = (_sig(series, config, k) for k in ("q_d", "qd_d", "tau_d"))
    axis9 = [str(i) for i in range(1, 10)]

    # ---- states scaled by (3.23)
    panels = []
    if q is not None:
        s = np.array(limits.q_scale_deg()[: q.shape[1]]) / DEG
        panels.append((r"$q_i / q_{s,s,i}$", q / s, None if q_d is None else q_d / s))
    if qd is not None:
        s = np.array(limits.qd_scale_deg_s()[: qd.shape[1]]) / DEG
        panels.append((r"$\dot q_i / \dot q_{s,s,i}$", qd / s, None if qd_d is None else qd_d / s))
    if tau is not None:
        s = np.array(limits.tau_nm[: tau.shape[1]])
        panels.append((r"$\tau_i / M_{s,s,i}$", tau / s, None if tau_d is None else tau_d / s))
    if panels:
        fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), sharex=True,
                                 squeeze=False)
        for ax, (label, y, yd) in zip(axes[:, 0], panels):
            _lines(ax, t, y, yd, axis9)
            ax.axhline(1, color="0.8", lw=0.6)
            ax.axhline(-1, color="0.8", lw=0.6)
            if np.nanmax(np.abs(y)) > CLIP:  # diverged (Fig 5.1): keep the limits readable
                ax.set_ylim(-CLIP, CLIP)
                ax.text(0.01, 0.03, f"clipped at +-{CLIP:g}", transform=ax.transAxes, fontsize=7,
                        color="0.4")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            _mark(ax, t_switch)
        axes[0, 0].legend(ncol=9, fontsize=7, loc="upper right", title="axis", title_fontsize=7)
        axes[0, 0].set_title(f"{title}: states and inputs scaled by (3.23); desired dashed")
        written.append(_save(fig, out / "states.png"))

    # ---- errors of the swing-up (Figs 5.3, 5.5): up to 1 s after the switch
    panels = []
    su = t <= t_switch + 1.0 if t_switch is not None else np.ones_like(t, dtype=bool)
    te = t[su]
    if q is not None and q_d is not None:
        panels.append((r"$e_{q}$ [deg]", joint_error(q_d[su], q[su]) * DEG))
    if qd is not None and qd_d is not None:
        panels.append((r"$e_{\dot q}$ [deg/s]", (qd_d[su] - qd[su]) * DEG))
    if tau is not None and tau_d is not None:
        panels.append((r"$\Delta u = u - u_d$ [Nm]", tau[su] - tau_d[su]))
    if panels and te.size >= 2:
        fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), sharex=True,
                                 squeeze=False)
        for ax, (label, y) in zip(axes[:, 0], panels):
            _lines(ax, te, y, None, axis9)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            _mark(ax, t_switch)
        axes[0, 0].legend(ncol=9, fontsize=7, loc="upper right", title="axis", title_fontsize=7)
        axes[0, 0].set_title(f"{title}: errors with respect to the swing-up trajectory")
        written.append(_save(fig, out / "errors.png"))

    # ---- tool attachment point
    r, r_d, rd, rd_d = (_sig(series, config, k) for k in ("r", "r_d", "rd", "rd_d"))
    if r is not None:
        fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
        for i, ax in enumerate(axes):
            ax.plot(t, r[:, i], color=f"C{i}", lw=1.1)
            if r_d is not None:
                ax.plot(t, r_d[:, i], color=f"C{i}", lw=0.6, ls="--")
            ax.axhline(r[0, i], color="0.6", lw=0.6, ls=":")
            ax.set_ylabel(f"$r_{'xyz'[i]}$ [m]")
            ax.grid(alpha=0.3)
            _mark(ax, t_switch)
        axes[0].set_title(f"{title}: tool attachment point (dotted: r at t = 0)")
        written.append(_save(fig, out / "tool.png"))

    # ---- Cartesian errors of the inner loop: the controller's own (5.6, 5.7) or r - r_d
    e_r, e_rd = (_sig(series, config, k) for k in ("e_r", "e_rd"))
    panels = []
    if e_r is not None:
        panels.append(("$e_r$ [mm]", e_r * 1e3))
    elif r is not None and r_d is not None:
        panels.append(("$r - r_d$ [mm]", (r - r_d) * 1e3))
    if e_rd is not None:
        panels.append((r"$e_{\dot r}$ [mm/s]", e_rd * 1e3))
    elif r is not None and rd_d is not None:
        if rd is None and t.size >= 3:
            rd = np.gradient(r, t, axis=0)
        if rd is not None:
            panels.append((r"$\dot r - \dot r_d$ [mm/s]", (rd - rd_d) * 1e3))
    if panels:
        mask = t >= t_switch if t_switch is not None else np.ones_like(t, dtype=bool)
        if mask.sum() >= 2:
            fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.8 * len(panels)),
                                     sharex=True, squeeze=False)
            for ax, (label, y) in zip(axes[:, 0], panels):
                _lines(ax, t[mask], y[mask], None, ["x", "y", "z"])
                ax.set_ylabel(label)
                ax.grid(alpha=0.3)
            axes[0, 0].legend(ncol=3, fontsize=7, loc="upper right")
            axes[0, 0].set_title(f"{title}: Cartesian errors (stabilization phase)")
            written.append(_save(fig, out / "cartesian_errors.png"))
    return written
