"""The figure and CSV helpers of `gcs analyze` (gcs_scripts/analyze.py): time plots with the paper's stages
I/II/III shaded (Figs. 9, 10, 12-18), the 3D and top-view tracks (Fig. 11), CSV series. matplotlib is
imported on the first figure, not with the module."""

from __future__ import annotations

import csv
import os
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

STAGE_LABELS = {"takeoff": "I", "cruise": "II", "landing": "III"}
STAGE_COLORS = {"takeoff": "#cfe3ff", "cruise": "#d8f5d0", "landing": "#ffe2c2"}


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def stage_spans(t: np.ndarray, stages: list[str]) -> list[tuple[str, float, float]]:
    spans: list[tuple[str, float, float]] = []
    if len(t) == 0:
        return spans
    start = 0
    for i in range(1, len(stages) + 1):
        if i == len(stages) or stages[i] != stages[start]:
            t1 = float(t[i]) if i < len(t) else float(t[-1])
            spans.append((stages[start], float(t[start]), t1))
            start = i
    return spans


def shade(ax: Any, spans: list[tuple[str, float, float]]) -> None:
    for name, t0, t1 in spans:
        if name not in STAGE_COLORS:
            continue
        ax.axvspan(t0, t1, color=STAGE_COLORS[name], alpha=0.6, lw=0, zorder=0)


def label_stages(ax: Any, spans: list[tuple[str, float, float]]) -> None:
    for name, t0, t1 in spans:
        label = STAGE_LABELS.get(name)
        if label and t1 > t0:
            ax.text(0.5 * (t0 + t1), 1.01, label, transform=ax.get_xaxis_transform(), ha="center",
                    va="bottom", fontsize=9, fontweight="bold")


def figure(**kwargs: Any) -> Figure:
    """A matplotlib Figure. matplotlib is imported here, on first use, not with the module: every `gcs` command
    loads this module for its subparser, and the others start about half a second sooner without it."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def save(fig: Figure, out_dir: str, name: str, files: list[str]) -> None:
    path = os.path.join(out_dir, name)
    fig.savefig(path, dpi=110)
    files.append(name)


def write_csv(out_dir: str, name: str, header: list[str], columns: list[Any], files: list[str]) -> None:
    rows = zip(*[list(c) for c in columns], strict=True)
    with open(os.path.join(out_dir, name), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])
    files.append(name)


def time_plot(out_dir: str, name: str, title: str, t: np.ndarray, panels: list[tuple[str, list]],
               spans: list[tuple[str, float, float]], files: list[str]) -> None:
    """One figure, one panel per (ylabel, [(values, label, style), ...]), shared time axis."""
    n = len(panels)
    height = 2.3 * n + 0.6
    fig = figure(figsize=(9, height))
    # fixed margins in inches (room for the y label and its ticks, the title and the stage labels, the time axis),
    # not matplotlib's constrained layout: that lays the figure out by drawing it once more, ~40 % of its cost
    top, bottom, gap = 0.62, 0.5, 0.32
    panel = (height - top - bottom - gap * (n - 1)) / n
    fig.subplots_adjust(left=0.95 / 9, right=1 - 0.2 / 9, top=1 - top / height, bottom=bottom / height,
                        hspace=gap / panel)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for k, (ax, (ylabel, lines)) in enumerate(zip(axes, panels, strict=True)):
        shade(ax, spans)
        for values, label, style in lines:
            ax.plot(t, values, style, lw=1.0, label=label)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if any(label for _, label, _ in lines):
            ax.legend(loc="upper right", fontsize=8)
        ax.text(0.005, 0.97, f"{chr(ord('a') + k)})", transform=ax.transAxes, va="top", fontsize=9)
        if k == 0:
            label_stages(ax, spans)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    save(fig, out_dir, name, files)


def track_plots(out_dir: str, prefix: str, pos: np.ndarray, ref: np.ndarray | None,
                 path_poses: np.ndarray | None, files: list[str]) -> None:
    fig = figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], "C0", lw=1.2, label="actual")
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.0, label="reference")
    if path_poses is not None and len(path_poses):
        ax.plot(path_poses[:, 0], path_poses[:, 1], path_poses[:, 2], "o:", color="grey", ms=3, lw=0.8,
                label="planned path")
    ax.set_xlabel("X east [m]")
    ax.set_ylabel("Y north [m]")
    ax.set_zlabel("Z up [m]")
    ax.legend(fontsize=8)
    ax.set_title("3D track (Fig. 11)", fontsize=10)
    save(fig, out_dir, f"{prefix}track_3d.png", files)

    fig = figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(pos[:, 0], pos[:, 1], "C0", lw=1.2, label="actual")
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.0, label="reference")
    if path_poses is not None and len(path_poses):
        ax.plot(path_poses[:, 0], path_poses[:, 1], "o:", color="grey", ms=3, lw=0.8, label="planned path")
    ax.set_xlabel("X east [m]")
    ax.set_ylabel("Y north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Track, top view (Fig. 11)", fontsize=10)
    save(fig, out_dir, f"{prefix}track_top.png", files)


# ------------------------------------------------------------------------------------------------ metrics
