"""Figures of the paper run (docs/results.md): every run stays visible, legends stay off the data.

* :func:`runs_figure` / :func:`plot_runs` — speed and obstacle distance over time of one run per
  architecture (paper Fig. "Example run from Exp. 2"). Each architecture has its own colour, line
  style and marker (:data:`ARCH_STYLES`), markers placed at staggered ticks, and earlier lines
  drawn wider, so a run lying exactly under another stays visible; such a run is also named in
  its legend entry ("= PS"). One legend, to the right of the axes.
* :func:`interventions_figure` / :func:`plot_interventions` — grouped bars of the intervention
  levels per architecture (paper Fig. "Analysis of safety layer interventions"), legend above
  the axes.
* :func:`label_frames` / :func:`write_gif` — the animation, each frame with a header: title
  (scenario, architecture), the time and the safety-layer level, and the ego colour legend.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from synsimplex.architectures import LABELS as ARCH_LABELS  # display labels, defined once
from synsimplex.experiments.campaign_store import atomic_output
from synsimplex.sim.metrics import ARCHITECTURE_ORDER, INTERVENTION_LEVELS


#: colour, line style, marker per architecture: no two alike in any of the three.
ARCH_STYLES: dict[str, tuple[str, Any, str]] = {
    "ml": ("tab:blue", "-", "o"),
    "ps": ("tab:orange", "--", "s"),
    "ss-m2s": ("tab:green", "-.", "^"),
    "ss-s2m": ("tab:red", ":", "D"),
    "ss": ("tab:purple", (0, (6, 2, 1, 2, 1, 2)), "v"),
}
_SPARE_STYLES = (("tab:brown", (0, (1, 1)), "P"), ("tab:gray", (0, (8, 3)), "X"), ("tab:olive", (0, (3, 1, 1, 1)), "*"))

#: Trace keys tried, in order, for time (s), ego speed (m/s) and distance to the obstacle (m).
#: (sim/runner.py TRACE_FIELDS: ``t``, ``speed``, ``distance_to_obstacle``, ``speed_cap``.)
TIME_KEYS = ("t", "t_s", "time_s")
SPEED_KEYS = ("speed", "speed_mps", "ego_speed_mps")
DISTANCE_KEYS = ("distance_to_obstacle", "obstacle_distance_m", "distance_m")
LEVEL_KEYS = ("level",)

MARKERS_PER_LINE = 12  # markers along each line (staggered between architectures)


def atomic_savefig(fig, path: Path) -> Path:
    """Save ``fig`` to ``path`` through a temp file and an atomic rename."""
    path = Path(path)
    with atomic_output(path, suffix=path.suffix) as tmp:  # the suffix tells savefig the format
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    return path


def pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def series(trace: Mapping[str, Sequence], keys: Sequence[str]) -> list | None:
    for k in keys:
        if k in trace and trace[k] is not None and len(trace[k]):
            return list(trace[k])
    return None


def _ordered(archs) -> list[str]:
    return sorted(archs, key=lambda a: (ARCHITECTURE_ORDER.index(a) if a in ARCHITECTURE_ORDER else 99, a))


def arch_style(arch: str, index: int) -> tuple[str, Any, str]:
    """(colour, line style, marker) of ``arch`` (index: its place in the figure, for others)."""
    return ARCH_STYLES.get(arch, _SPARE_STYLES[index % len(_SPARE_STYLES)])


def _curves(trace: Mapping[str, Sequence], arch: str) -> tuple[list, list | None, list | None]:
    t = series(trace, TIME_KEYS)
    if t is None:
        raise ValueError(f"trace of {arch!r} has no time series (one of {', '.join(TIME_KEYS)})")
    v = series(trace, SPEED_KEYS)
    d = series(trace, DISTANCE_KEYS)
    return t, v, None if d is None else [math.nan if x is None else x for x in d]


def runs_figure(traces: Mapping[str, Mapping[str, Sequence]], *, title: str = "Exp 2: one run per architecture",
                v_max_safe_mps: float | None = None):
    """The figure of :func:`plot_runs` (a matplotlib Figure; the caller closes it)."""
    plt = pyplot()
    fig, (ax_v, ax_d) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    archs = _ordered(traces)
    curves = {a: _curves(traces[a], a) for a in archs}
    n = len(archs)
    for i, arch in enumerate(archs):
        t, v, d = curves[arch]
        colour, ls, marker = arch_style(arch, i)
        same = [ARCH_LABELS.get(b, b) for b in archs[:i] if curves[b] == curves[arch]]
        label = ARCH_LABELS.get(arch, arch) + (f" (= {same[0]})" if same else "")
        step = max(1, len(t) // MARKERS_PER_LINE)
        style = dict(color=colour, ls=ls, marker=marker, markersize=5, markevery=(i * step // max(n, 1), step),
                     lw=1.2 + 0.45 * (n - 1 - i), label=label, zorder=2 + i)
        if v is not None:
            ax_v.plot(t[: len(v)], v, **style)
        if d is not None:
            ax_d.plot(t[: len(d)], d, **style)
        lv = series(traces[arch], LEVEL_KEYS)
        if lv is not None and v is not None:  # mark the ticks where the safety layer intervened
            for level, mk in (("throttle_release", "o"), ("brake", "x")):
                idx = [k for k, x in enumerate(lv[: len(v)]) if x == level]
                if idx:
                    ax_v.scatter([t[k] for k in idx], [v[k] for k in idx], marker=mk, s=12, color=colour, zorder=10)
    if v_max_safe_mps is not None and math.isfinite(v_max_safe_mps):
        ax_v.axhline(v_max_safe_mps, color="k", ls=(0, (2, 2)), lw=1, label="v_max_safe")
    ax_v.set_ylabel("ego speed, m/s\n(small o throttle release, x brake)")
    ax_d.set_ylabel("distance to obstacle, m")
    ax_d.set_xlabel("time, s")
    ax_v.set_title(title)
    for ax in (ax_v, ax_d):
        ax.grid(alpha=0.3)
    handles, labels = ax_v.get_legend_handles_labels()
    if not handles:
        handles, labels = ax_d.get_legend_handles_labels()
    if handles:  # outside the data: to the right of both axes
        fig.legend(handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8, title="architecture")
    fig.tight_layout()
    return fig


def plot_runs(traces: Mapping[str, Mapping[str, Sequence]], path: Path | str, *, title: str = "Exp 2: one run per architecture",
              v_max_safe_mps: float | None = None) -> Path:
    """Speed (m/s) and distance to the obstacle (m) over time (s) of one run per architecture on
    one figure (paper Fig. "Example run from Exp. 2"). ``traces`` maps architecture → trace dict."""
    fig = runs_figure(traces, title=title, v_max_safe_mps=v_max_safe_mps)
    try:
        return atomic_savefig(fig, Path(path))
    finally:
        pyplot().close(fig)


def interventions_figure(groups: Mapping[str, Mapping[str, Any]], *, title: str = "Exp 2: safety-layer interventions"):
    """The figure of :func:`plot_interventions` (the caller closes it)."""
    plt = pyplot()
    levels = [lv for lv in INTERVENTION_LEVELS if lv != "none"]
    archs = [a for a in _ordered(groups)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    width = 0.8 / max(1, len(levels))
    hatches = ("", "//", "..", "xx")
    for ax, field, ylabel in ((axes[0], "occurred", "share of runs with the level"),
                              (axes[1], "interventions", "mean control ticks per run")):
        for j, level in enumerate(levels):
            xs = [i + (j - (len(levels) - 1) / 2) * width for i in range(len(archs))]
            ys = [groups[a].get(field, {}).get(level, 0.0) for a in archs]
            ax.bar(xs, ys, width=width, label=level.replace("_", " "), hatch=hatches[j % len(hatches)],
                   edgecolor="black", linewidth=0.5)
        ax.set_xticks(range(len(archs)), [ARCH_LABELS.get(a, a) for a in archs], fontsize=8)
        for i, a in enumerate(archs):  # an empty group is a measurement, not a missing bar
            if not any(groups[a].get(field, {}).get(level, 0.0) for level in levels):
                ax.text(i, 0.0, "none", ha="center", va="bottom", fontsize=8, color="0.3")
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 1.05)
    fig.suptitle(title, y=1.0)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    # above the axes, below the title: never over a bar
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.96), ncol=len(levels), fontsize=8,
               frameon=False)
    return fig


def plot_interventions(groups: Mapping[str, Mapping[str, Any]], path: Path | str, *,
                       title: str = "Exp 2: safety-layer interventions") -> Path:
    """Grouped bars per architecture of one study (paper Fig. "Analysis of safety layer
    interventions in Exp. 2"): left, the share of runs in which each intervention level
    (throttle release, brake, speed cap) occurred; right, the mean control ticks per run at each
    level. ``groups`` = ``summary["exp2"]``."""
    fig = interventions_figure(groups, title=title)
    try:
        return atomic_savefig(fig, Path(path))
    finally:
        pyplot().close(fig)


HEADER_PX = 44  # height of the text band added above each animation frame


def label_frames(frames: Sequence[Any], *, title: str = "", captions: Sequence[str] | None = None,
                 legend: Sequence[tuple[str, tuple[int, int, int]]] = ()) -> list:
    """Each frame with a white header band: ``title`` and the frame's caption (e.g. time and
    level) on the left, ``legend`` (label, RGB swatch) on the right. Returns new uint8 arrays."""
    import numpy as np
    from PIL import Image, ImageDraw, ImageFont

    if captions is not None and len(captions) != len(frames):
        raise ValueError(f"label_frames: {len(captions)} captions for {len(frames)} frames")
    font = ImageFont.load_default(size=13)
    out = []
    for i, frame in enumerate(frames):
        a = np.asarray(frame)[..., :3].astype(np.uint8)
        img = Image.new("RGB", (a.shape[1], a.shape[0] + HEADER_PX), "white")
        img.paste(Image.fromarray(a), (0, HEADER_PX))
        draw = ImageDraw.Draw(img)
        draw.text((6, 4), title, fill="black", font=font)
        if captions is not None:
            draw.text((6, 23), captions[i], fill="black", font=font)
        x = a.shape[1] - 6
        for label, rgb in reversed(legend):
            x -= int(draw.textlength(label, font=font))
            draw.text((x, 23), label, fill="black", font=font)
            x -= 16
            draw.rectangle((x, 25, x + 11, 36), fill=tuple(rgb), outline="black")
            x -= 10
        if legend:
            draw.text((x - int(draw.textlength("ego colour:", font=font)), 23), "ego colour:", fill="black", font=font)
        out.append(np.asarray(img))
    return out


def write_gif(frames: Sequence[Any], path: Path | str, *, fps: float = 10.0, title: str | None = None,
              captions: Sequence[str] | None = None, legend: Sequence[tuple[str, tuple[int, int, int]]] = ()) -> Path:
    """Write RGB frames ((H, W, 3) uint8 arrays, e.g. highway-env renders) as a looping GIF (atomic);
    with ``title`` / ``captions`` / ``legend``, each frame gets the header of :func:`label_frames`."""
    import imageio.v2 as imageio
    import numpy as np

    if not frames:
        raise ValueError("write_gif: no frames to write (run the episode with render=True)")
    arrays = [np.asarray(f) for f in frames]
    for i, a in enumerate(arrays):
        if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[:2] != arrays[0].shape[:2]:
            raise ValueError(f"write_gif: frame {i} has shape {a.shape}, expected {arrays[0].shape[:2] + (3,)}")
    if title is not None or captions is not None or legend:
        arrays = label_frames(arrays, title=title or "", captions=captions, legend=legend)
    path = Path(path)
    with atomic_output(path, suffix=".gif") as tmp:
        imageio.mimsave(tmp, [a[..., :3].astype(np.uint8) for a in arrays], format="GIF",
                        duration=1000.0 / fps, loop=0)
    return path


__all__ = ["ARCH_LABELS", "ARCH_STYLES", "interventions_figure", "label_frames", "plot_interventions", "plot_runs",
           "runs_figure", "write_gif"]
