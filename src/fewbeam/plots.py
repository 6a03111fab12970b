"""Figures, written as PNG files with labelled axes and units.

Each function takes the objects it draws and a path, writes the file and
returns the path it wrote (a path without a figure format's extension gets
``.png``).  Degrees appear only here, on axes.  The figure names follow the
labels of the paper's figures (``fig0`` beam patterns, ``fig9`` returns).
Every figure is meant to be read without the code beside it: what a line
style means is in its legend, not only in a title.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backend_bases import FigureCanvasBase  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from .sonar import Ping, PingSimulator  # noqa: E402

_BEAM_STYLES = ("-", "--", ":", "-.")

FORMATS = frozenset(FigureCanvasBase.get_supported_filetypes())
"""File extensions (without the dot) that a figure can be written as."""

UNMAPPED_COLOUR = "#cfdcea"
"""Background of the local map where the grid has no cell (outside its sectors and range)."""


def _beam_label(beam, i):
    return beam.name or f"beam {i}"


def beam_pattern(sim: PingSimulator, path: str | Path, *, target_strength_db: float,
                 design_range_m: float) -> Path:
    """Two-way beam-pattern loss vs azimuth for every beam, cut-off angles marked (paper fig0)."""
    sonar = sim.sonar
    azimuth = np.radians(np.linspace(-60.0, 60.0, 2401))
    cutoffs = sim.cutoff_angles(target_strength_db, design_range_m)
    fig, ax = plt.subplots(figsize=(8.4, 4.2))
    for i, beam in enumerate(sonar.beams):
        colour = f"C{i}"
        detectable = bool(np.all(np.isfinite(cutoffs[i])))
        label = _beam_label(beam, i) + ("" if detectable else " (no cut-off: not detectable)")
        ax.plot(np.degrees(azimuth), beam.loss_db(azimuth, 0.0), color=colour,
                ls=_BEAM_STYLES[i % len(_BEAM_STYLES)], label=label)
        for edge in cutoffs[i]:
            if np.isfinite(edge):
                ax.axvline(math.degrees(edge), color=colour, ls=(0, (4, 3)), lw=0.8, alpha=0.8)
    levels = sorted({b.width_level_db for b in sonar.beams})
    for level in levels:
        ax.axhline(-level, color="0.35", lw=0.8, ls=":")
        ax.text(-59.0, -level + 0.6, f"−{level:g} dB: beam width", fontsize=7, color="0.3",
                va="bottom")
    handles, labels = ax.get_legend_handles_labels()
    handles += [Line2D([], [], color="0.35", lw=0.8, ls=":"),
                Line2D([], [], color="0.35", lw=0.8, ls=(0, (4, 3)))]
    labels += [", ".join(f"−{v:g}" for v in levels) + " dB: beam-width level",
               f"cut-off angles (beam's colour):\nTS {target_strength_db:g} dB "
               f"at {design_range_m:g} m"]
    ax.set_ylim(-60.0, 2.0)
    ax.set_xlim(-60.0, 60.0)
    ax.set_xlabel("azimuth from vehicle axis (deg, port positive)")
    ax.set_ylabel("two-way beam-pattern loss (dB)")
    ax.set_title(f"{sonar.name}: two-way beam patterns and cut-off angles", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(handles, labels, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0)
    return _save(fig, path)


def returns(sim: PingSimulator, ping: Ping, path: str | Path, *, title: str = "") -> Path:
    """Received level vs range for every beam of one ping, with each beam's mean background
    plus the detection threshold (paper fig9).  Colours are beams; the line style says which
    curve is the return and which the threshold, in the legend."""
    fig, ax = plt.subplots(figsize=(8.6, 4.2))
    background_db = 10.0 * np.log10(ping.background)
    threshold = sim.sonar.detection_threshold_db
    n = sim.sonar.n_beams
    for i in range(n):
        colour = f"C{i}"
        ax.plot(ping.range_m, ping.level_db[i], color=colour, lw=0.7, alpha=0.9)
    for i in range(n):   # earlier beams wider: symmetric beams' thresholds coincide, both show
        ax.plot(ping.range_m, background_db[i] + threshold, color=f"C{i}",
                lw=1.6 + 1.4 * (n - 1 - i) / max(n - 1, 1), ls=(0, (5, 2)))
    handles = [Patch(color=f"C{i}", label=_beam_label(b, i))
               for i, b in enumerate(sim.sonar.beams)]
    handles += [Line2D([], [], color="0.3", lw=0.7, label="received level (one ping)"),
                Line2D([], [], color="0.3", lw=1.8, ls=(0, (5, 2)),
                       label=f"mean background + detection\nthreshold ({threshold:.1f} dB)")]
    ax.set_xlabel("range (m)")
    ax.set_ylabel("received level (dB re 1 µPa)")
    ax.set_title(title or f"{sim.sonar.name}: one ping", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0)
    return _save(fig, path)


def background(sim: PingSimulator, path: str | Path) -> Path:
    """Mean reverberation and noise components per beam vs range."""
    levels = sim.mean_levels_db()
    n = sim.sonar.n_beams
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.6), sharey=True, squeeze=False)
    for i, (ax, beam) in enumerate(zip(axes[0], sim.sonar.beams, strict=True)):
        for key, style in (("seafloor", "-"), ("surface", "--"), ("volume", ":"),
                           ("noise", "-."), ("background", "-")):
            lw = 2.0 if key == "background" else 1.0
            ax.plot(sim.range_m, levels[key][i], ls=style, lw=lw, label=key)
        ax.set_title(_beam_label(beam, i), fontsize=9)
        ax.set_xlabel("range (m)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("mean level (dB re 1 µPa)")
    axes[0][0].set_ylim(bottom=max(np.nanmin(levels["noise"]) - 30.0, -50.0))
    axes[0][-1].legend(fontsize=7)
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    if path.suffix.lower().lstrip(".") not in FORMATS:
        path = path.with_name(path.name + ".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- the grid


def _polar_axes(grid, *, max_range_m=None, figsize=(6.4, 4.8)):
    fig = plt.figure(figsize=figsize)
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")      # vehicle axis up
    ax.set_theta_direction(1)            # counter-clockwise = port to the left
    lo = float(grid.sector_edges_rad.min())
    hi = float(grid.sector_edges_rad.max())
    pad = 0.1 * (hi - lo)
    ax.set_thetamin(math.degrees(lo - pad))
    ax.set_thetamax(math.degrees(hi + pad))
    ax.set_rlim(0.0, max_range_m or grid.max_range_m)
    # azimuth grid lines exactly on the sector edges, so that no edge looks doubled
    edges = np.unique(np.round(np.degrees(grid.sector_edges_rad.ravel()), 6))
    ax.set_thetagrids(edges, [f"{e:+.1f}°" for e in edges], fontsize=8)
    ax.tick_params(axis="y", labelsize=8)
    return fig, ax


_POLAR_AXES_LABEL = ("radial axis: range (m); around: azimuth of the sector edges "
                     "(deg, positive to port)")


def polar_grid(grid, path: str | Path, *, highlight: tuple[int, int] | None = None,
               max_range_m: float = 12.0, title: str = "") -> Path:
    """The discretized map: rings × beam-matched sectors, one cell shaded (paper fig1)."""
    fig, ax = _polar_axes(grid, max_range_m=max_range_m)
    ax.grid(False)                       # the cells' own edges are the grid
    rings = grid.ring_edges_m[grid.ring_edges_m <= max_range_m + 1e-9]
    for j, (lo, hi) in enumerate(grid.sector_edges_rad):
        theta = np.linspace(lo, hi, 50)
        for r in rings:
            ax.plot(theta, np.full_like(theta, r), color="0.3", lw=0.5)
        for edge in (lo, hi):
            ax.plot([edge, edge], [0.0, rings[-1]], color="0.1", lw=1.0)
        if highlight is not None and highlight[0] == j:
            i = highlight[1]
            ax.fill_between(theta, grid.ring_edges_m[i], grid.ring_edges_m[i + 1], color="C1",
                            alpha=0.8, label=f"cell c[{i + 1},{j + 1}]")
    default = (f"polar map: {grid.n_sectors} sector(s), l_c = {grid.cell_length_m:.3f} m "
               f"(first {max_range_m:g} m of {grid.max_range_m:.0f} m)")
    ax.set_title(title or default, fontsize=9)
    if highlight is not None:
        ax.legend(fontsize=8, loc="lower left")
    ax.set_xlabel(_POLAR_AXES_LABEL, fontsize=8)
    return _save(fig, path)


def local_map(grid, belief: np.ndarray, path: str | Path, *, title: str = "",
              max_range_m: float | None = None) -> Path:
    """Polar heat map of obstacle probability in the vehicle frame (paper fig8).

    Cells are grey from white (p ≤ 10⁻⁴) to black (p = 1); cells with
    p ≥ 0.5 are also ringed in red, because at full range a cell is thinner
    than a pixel.  Where the grid has no cell (outside the sectors) the
    background is blue-grey, distinct from p ≈ 0.  Lines mark the sector
    boundaries; the title says which range is drawn.
    """
    shown = max_range_m or grid.max_range_m
    fig, ax = _polar_axes(grid, max_range_m=shown, figsize=(7.6, 5.0))
    ax.set_facecolor(UNMAPPED_COLOUR)
    ax.grid(axis="x", visible=False)
    ax.grid(axis="y", color="0.6", lw=0.5, alpha=0.6)
    norm = matplotlib.colors.LogNorm(vmin=1e-4, vmax=1.0)
    mesh = None
    centres = grid.ring_edges_m[:-1] + 0.5 * np.diff(grid.ring_edges_m)
    hot_theta, hot_r = [], []
    for j, (lo, hi) in enumerate(grid.sector_edges_rad):
        theta = np.array([lo, hi])
        mesh = ax.pcolormesh(theta, grid.ring_edges_m, np.clip(belief[j][:, None], 1e-4, 1.0),
                             cmap="Greys", norm=norm, shading="flat")
        occupied = np.flatnonzero((belief[j] >= 0.5) & (centres <= shown))
        hot_theta += [0.5 * (lo + hi)] * occupied.size
        hot_r += centres[occupied].tolist()
    for edge in np.unique(grid.sector_edges_rad.ravel()):
        ax.plot([edge, edge], [0.0, shown], color="C0", lw=1.0)
    if hot_r:
        ax.plot(hot_theta, hot_r, ls="", marker="o", ms=6, mfc="none", mec="C3", mew=1.2)
    fig.colorbar(mesh, ax=ax, pad=0.12, shrink=0.75, label="P(obstacle in cell)")
    handles = [Patch(facecolor=UNMAPPED_COLOUR, edgecolor="0.5", label="not mapped"),
               Line2D([], [], color="C0", lw=1.0, label="sector boundaries"),
               Line2D([], [], ls="", marker="o", ms=6, mfc="none", mec="C3", mew=1.2,
                      label="cells with P ≥ 0.5")]
    ax.legend(handles=handles, fontsize=8, loc="lower left", bbox_to_anchor=(-0.32, -0.02))
    drawn = (f"first {shown:.0f} m of the {grid.max_range_m:.0f} m mapped"
             if shown < grid.max_range_m else f"all {grid.max_range_m:.0f} m")
    ax.set_title(f"{title or 'local map (vehicle frame, bow up)'}; {drawn}", fontsize=9)
    ax.set_xlabel(_POLAR_AXES_LABEL, fontsize=8)
    return _save(fig, path)


def propagation(grid, before: np.ndarray, translated: np.ndarray, rotated: np.ndarray,
                path: str | Path, *, title: str = "", max_range_m: float | None = None) -> Path:
    """Translational (left) and rotational (right) propagation of one cell's belief (paper fig2)."""
    fig = plt.figure(figsize=(9.0, 4.2))
    lo = float(grid.sector_edges_rad.min())
    hi = float(grid.sector_edges_rad.max())
    pad = 0.1 * (hi - lo)
    for k, (after, label) in enumerate(((translated, "after translation"),
                                        (rotated, "after rotation"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="polar")
        ax.set_theta_zero_location("N")
        ax.set_thetamin(math.degrees(lo - pad))
        ax.set_thetamax(math.degrees(hi + pad))
        ax.set_rlim(0.0, max_range_m or grid.max_range_m)
        edges = np.unique(np.round(np.degrees(grid.sector_edges_rad.ravel()), 6))
        ax.set_thetagrids(edges, [f"{e:+.1f}°" for e in edges], fontsize=8)
        for j, (s_lo, s_hi) in enumerate(grid.sector_edges_rad):
            theta = np.array([s_lo, s_hi])
            ax.pcolormesh(theta, grid.ring_edges_m, after[j][:, None], cmap="Blues",
                          vmin=0.0, vmax=float(before.max()), shading="flat")
            src = before[j] > 0.5 * before.max()
            for i in np.flatnonzero(src):
                t = np.linspace(s_lo, s_hi, 20)
                inner, outer = grid.ring_edges_m[i], grid.ring_edges_m[i + 1]
                ax.plot(np.r_[t, t[::-1], t[0]],
                        np.r_[np.full(20, inner), np.full(20, outer), inner], color="C3", lw=1.2)
        ax.set_title(label, fontsize=9)
    fig.suptitle(title or "propagation of one cell (red outline: before)", fontsize=9)
    return _save(fig, path)


# --------------------------------------------------------------------------- episodes


VEHICLE_STYLES = (("C0", "-"), ("C2", "--"), ("C4", "-."), ("C5", "--"), ("C6", ":"),
                  ("C8", "-."))
"""Colour and line style of the sonar vehicles' paths in :func:`sample_run`, in turn."""

BASELINE_STYLES = {"never": ("C3", ":"), "oracle": ("C1", "-")}
"""The baselines keep their style in every figure (a label starting with the key);
obstacles are grey, so no vehicle shares their colour."""


def sample_run(world, obstacles, paths: dict, path: str | Path, *, outcomes: dict | None = None,
               marker=None, marker_label: str = "before the first turn", title: str = "") -> Path:
    """Paths of several vehicles on one map, obstacles as grey discs (paper fig6).

    ``paths`` maps a label to an (n, 2) array of x, y; ``outcomes`` maps the
    same labels to the episode outcome, shown in the legend, with a cross
    where a vehicle collided; ``marker`` is an (x, y) point to mark (the
    instant before the three-beam vehicle turns), labelled ``marker_label``.
    """
    outcomes = outcomes or {}
    fig, ax = plt.subplots(figsize=(8.6, 6.0))
    for x, y, r in zip(obstacles.x_m, obstacles.y_m, obstacles.radius_m, strict=True):
        ax.add_patch(matplotlib.patches.Circle((x, y), r, facecolor="0.72", edgecolor="0.3",
                                               lw=0.8))
    handles = [Patch(facecolor="0.72", edgecolor="0.3", label="obstacles")]
    crossed = False
    others = 0
    for k, (label, xy) in enumerate(paths.items()):
        style = next((v for key, v in BASELINE_STYLES.items() if label.startswith(key)), None)
        if style is None:
            style = VEHICLE_STYLES[others % len(VEHICLE_STYLES)]
            others += 1
        colour, ls = style
        outcome = outcomes.get(label)
        text = f"{label}: {outcome}" if outcome else label
        # earlier paths wider, so that identical paths (never-avoid and oracle on an open
        # line) both stay visible
        width = 1.3 + 0.55 * (len(paths) - 1 - k)
        line, = ax.plot(xy[:, 0], xy[:, 1], color=colour, ls=ls, lw=width, label=text)
        handles.append(line)
        if outcome == "collision":
            ax.plot(xy[-1, 0], xy[-1, 1], marker="X", ms=11, color=colour, mec="k", mew=0.8,
                    zorder=5)
            crossed = True
    if crossed:
        handles.append(Line2D([], [], ls="", marker="X", ms=9, color="0.6", mec="k",
                              label="collision (in the path's colour)"))
    if marker is not None:
        star, = ax.plot(*marker, marker="*", color="gold", ms=15, mec="k", ls="",
                        label=marker_label, zorder=6)
        handles.append(star)
    ax.axvline(world.length_m, color="0.5", lw=0.8)
    ax.set_xlim(0.0, world.length_m)
    ax.set_ylim(0.0, world.width_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m); the goal is the far edge")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "sample run", fontsize=9)
    # long legend lines: at these widths a short dash-dot swatch looks solid
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0),
              borderaxespad=0.0, handlelength=4.5)
    ax.grid(alpha=0.3)
    return _save(fig, path)
