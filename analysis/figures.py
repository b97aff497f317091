"""Figures: behaviour maps with separation lines, trajectory contours, depth and run-out maps.

Every function takes `ax=None` (or `axes=None` for panel grids) and returns the figure.
They accept DRFT sweeps and DEM maps alike: a table with `g`, `gravity`, `froude`,
`angle_deg`, `gamma_s` or `cohesion`, `outcome` (the sweep schema).
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is assumed

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap
from matplotlib.patches import Circle, Patch

import drft

from .separation import fit_separation, published_coefficients, separation_angle
from .separation import pi5 as pi5_of

__all__ = ["OUTCOME_COLOURS", "behaviour_maps", "trajectory_contours", "depth_runout_maps", "plate_fits"]

#: The paper's colours: black full-stop, red roll-out, white ricochet; grey unresolved.
OUTCOME_COLOURS = {"full-stop": "black", "roll-out": "red", "ricochet": "white", "unresolved": "0.6"}
_ORDER = list(OUTCOME_COLOURS)
_GRAVITY_ORDER = ["earth", "moon", "bennu"]


def _panel_keys(df: pd.DataFrame, column: str) -> list:
    vals = list(dict.fromkeys(df[column]))
    if column == "gravity":
        return sorted(vals, key=lambda g: _GRAVITY_ORDER.index(g) if g in _GRAVITY_ORDER else 99)
    return sorted(vals)


def _map_panel(ax, m: pd.DataFrame) -> None:
    fr = np.sort(m["froude"].unique())
    ang = np.sort(m["angle_deg"].unique())
    grid = np.full((len(ang), len(fr)), np.nan)
    for _, r in m.iterrows():
        i = int(np.searchsorted(ang, r["angle_deg"]))
        j = int(np.searchsorted(fr, r["froude"]))
        grid[i, j] = _ORDER.index(r["outcome"])

    def edges(c):
        if len(c) == 1:
            return np.array([c[0] - 0.5, c[0] + 0.5])
        mid = 0.5 * (c[1:] + c[:-1])
        return np.r_[c[0] - (mid[0] - c[0]), mid, c[-1] + (c[-1] - mid[-1])]

    cmap = ListedColormap([OUTCOME_COLOURS[o] for o in _ORDER])
    # Cells without a case (a DEM map still being computed) are hatched: blank would read as ricochet.
    ax.patch.set_facecolor("0.85")
    ax.patch.set_hatch("xx")
    ax.pcolormesh(edges(fr), edges(ang), grid, cmap=cmap, vmin=-0.5, vmax=len(_ORDER) - 0.5,
                  edgecolors="0.8", linewidth=0.3)


def behaviour_maps(
    df: pd.DataFrame,
    *,
    cohesion_column: str = "gamma_s",
    published: bool = True,
    fitted: bool = True,
    axes=None,
):
    """Grid of behaviour maps over (Fr, angle): rows gravity (Earth top), columns cohesion.

    Arguments:
        df: map rows (sweep schema); DRFT sweeps and DEM maps alike.
        cohesion_column: column whose values make the panel columns (`gamma_s`, J/m^2, or
            `cohesion`, Pa).
        published: overlay the paper's lines (dashed green ricochet/roll-out, solid blue
            roll-out/full-stop), where they have a real angle.
        fitted: overlay lines fitted to each panel (dotted), where the panel has enough
            boundary points.
        axes: an existing 2D array of axes, rows x columns.

    Returns:
        The figure; `fig.fits` holds the fitted coefficients per panel (list of dicts).
    """
    rows = _panel_keys(df, "gravity")
    cols = _panel_keys(df, cohesion_column)
    own = axes is None
    if own:
        fig, axes = plt.subplots(len(rows), len(cols), figsize=(3.2 * len(cols), 2.8 * len(rows)),
                                 squeeze=False, sharex=True, sharey=True)
    else:
        axes = np.atleast_2d(axes)
        fig = axes[0, 0].figure
    fits = []
    for i, grav in enumerate(rows):
        for j, coh in enumerate(cols):
            ax = axes[i, j]
            m = df[(df["gravity"] == grav) & (df[cohesion_column] == coh)]
            if m.empty:
                ax.set_axis_off()
                continue
            _map_panel(ax, m)
            g = float(m["g"].iloc[0])
            gs = float(m["gamma_s"].iloc[0]) if "gamma_s" in m else 0.0
            speeds = np.linspace(m["speed"].min(), m["speed"].max(), 200)
            fr_line = speeds / math.sqrt(g * drft.IMPACTOR_RADIUS)
            if published:
                c = published_coefficients(g, gs)
                p5 = pi5_of(speeds, g, gs)
                ax.plot(fr_line, separation_angle(p5, c["A_rc"], c["B_rc"]), "g--", lw=1.5, label="published rc")
                ax.plot(fr_line, separation_angle(p5, c["A_ro"], c["B_ro"]), "b-", lw=1.5, label="published ro")
            if fitted:
                for line, style in (("rc", "g:"), ("ro", "b:")):
                    try:
                        f = fit_separation(m, line)
                    except drft.ParameterError:
                        continue
                    fits.append({"gravity": grav, cohesion_column: coh, **f})
                    ax.plot(fr_line, separation_angle(pi5_of(speeds, g, gs), f["A"], f["B"]), style, lw=2,
                            label=f"fitted {line}")
            ax.set_ylim(m["angle_deg"].min() - 2.5, m["angle_deg"].max() + 2.5)
            ax.set_title(f"{grav}, {cohesion_column} = " + (f"{coh:.3g}" if isinstance(coh, (int, float)) else str(coh)),
                         fontsize=9)
            if i == len(rows) - 1:
                ax.set_xlabel("Froude number Fr")
            if j == 0:
                ax.set_ylabel("impact angle [deg]")
    handles = [Patch(facecolor=OUTCOME_COLOURS[o], edgecolor="0.5", label=o) for o in _ORDER]
    handles.append(Patch(facecolor="0.85", edgecolor="0.5", hatch="xx", label="no case"))
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=8, frameon=False)
    if own:
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
    fig.fits = fits
    return fig


def trajectory_contours(
    froude: float = 25.7,
    angle_deg: float = 40.0,
    cohesions_earth: tuple[float, ...] = (0.0, 1000.0),
    gravities: tuple[str, ...] = ("earth", "moon", "bennu"),
    *,
    outline_every: int = 40,
    settings: drft.SolverSettings = drft.SolverSettings(n_save=2001),
    axes=None,
):
    """The analogue of the paper's Figure matlab_implementation.

    Trajectories at `froude` and `angle_deg` for each cohesion (Earth value, Bond-scaled
    to each gravity, c* = c g*/g_E), Earth / Moon / Bennu overlaid in scaled coordinates
    (x/a, z/a), with the disc outline drawn every `outline_every` saved samples.

    Returns:
        The figure; `fig.table` is the DataFrame of the plotted trajectories.
    """
    if axes is None:
        fig, axes = plt.subplots(len(cohesions_earth), 1, figsize=(8, 2.6 * len(cohesions_earth)), squeeze=False)
        axes = axes[:, 0]
    else:
        axes = np.atleast_1d(axes)
        fig = axes[0].figure
    styles = {"earth": ("k", "-"), "moon": ("g", "--"), "bennu": ("r", ":")}
    rows = []
    for ax, c_e in zip(axes, cohesions_earth, strict=True):
        for name in gravities:
            g = drft.resolve_gravity(name)
            tr = drft.simulate(gravity=g, speed=drft.speed_from_froude(froude, g), angle_deg=angle_deg,
                               medium=drft.Medium(cohesion=c_e * g / drft.EARTH_GRAVITY), settings=settings)
            a = tr.radius
            xs, zs = tr.state[:, 0] / a, tr.state[:, 1] / a
            colour, ls = styles.get(name, ("0.3", "-"))
            ax.plot(xs, zs, color=colour, ls=ls, lw=1.5, label=f"{name} ({tr.outcome})")
            for k in range(0, len(xs), outline_every):
                ax.add_patch(Circle((xs[k], zs[k]), 1.0, fill=False, color=colour, ls=ls, lw=0.6, alpha=0.7))
            tu = math.sqrt(a / g)
            rows.append(pd.DataFrame({"cohesion_earth": c_e, "gravity": name, "t_scaled": tr.t / tu,
                                      "x_scaled": xs, "z_scaled": zs, "outcome": tr.outcome}))
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"Fr = {froude:g}, {angle_deg:g} deg, c = {c_e:g} Pa on Earth (Bond-scaled)", fontsize=9)
        ax.set_xlabel("x / a")
        ax.set_ylabel("z / a")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.table = pd.concat(rows, ignore_index=True)
    return fig


def depth_runout_maps(df: pd.DataFrame, *, axes=None):
    """Contour maps of penetration depth and run-out over (Fr, angle), one row per map.

    Arguments:
        df: sweep rows with `froude`, `angle_deg`, `max_depth` [m], `runout` [m]; one panel
            row per (gravity, cohesion) present.
    """
    a = drft.IMPACTOR_RADIUS
    keys = list(dict.fromkeys(zip(df["gravity"], df["cohesion"], strict=True)))
    if axes is None:
        fig, axes = plt.subplots(len(keys), 2, figsize=(9, 3.0 * len(keys)), squeeze=False)
    else:
        axes = np.atleast_2d(axes)
        fig = axes[0, 0].figure
    for i, (grav, coh) in enumerate(keys):
        m = df[(df["gravity"] == grav) & (df["cohesion"] == coh)]
        fr = np.sort(m["froude"].unique())
        ang = np.sort(m["angle_deg"].unique())
        for j, (col, label) in enumerate((("max_depth", "max depth / a"), ("runout", "run-out / a"))):
            piv = m.pivot_table(index="angle_deg", columns="froude", values=col).reindex(index=ang, columns=fr)
            cs = axes[i, j].contourf(fr, ang, piv.to_numpy() / a, levels=12, cmap="viridis")
            fig.colorbar(cs, ax=axes[i, j], label=label)
            axes[i, j].set_title(f"{grav}, c = {coh:.3g} Pa: {label}", fontsize=9)
            axes[i, j].set_xlabel("Froude number Fr")
            axes[i, j].set_ylabel("impact angle [deg]")
    fig.tight_layout()
    return fig


def plate_fits(fits: dict, *, axes=None):
    """Plate drag against the DRFT traction, one panel per series.

    Arguments:
        fits: {label: result of `fitting.fit_plate`} (its `runs`, `alpha_x`, `lambda`,
            `rho_c`).

    Each panel plots the steady horizontal stress F/A [Pa] of every run against rho_c v^2
    [Pa], with block errors, and the fitted line alpha_x z + lambda rho_c v^2 at the runs'
    centroid depth z: the intercept is the quasi-static alpha_x z, the slope lambda.

    Returns:
        The figure; `fig.table` is the per-run DataFrame behind it (SI).
    """
    labels = list(fits)
    if axes is None:
        fig, axes = plt.subplots(1, len(labels), figsize=(3.4 * len(labels), 3.2), squeeze=False)
        axes = axes[0]
    else:
        axes = np.atleast_1d(axes)
        fig = axes[0].figure
    tables = []
    for ax, label in zip(axes, labels, strict=True):
        f = fits[label]
        per = f["runs"].assign(series=label, rho_v2=f["rho_c"] * f["runs"]["speed"] ** 2)
        tables.append(per)
        ax.errorbar(per["rho_v2"], per["stress_x"], yerr=per["stress_x_err"], fmt="o", ms=4, capsize=2,
                    label="DEM plate runs")
        q = np.linspace(0.0, float(per["rho_v2"].max()) * 1.05, 50)
        lam = f["lambda"] if np.isfinite(f["lambda"]) else 0.0
        ax.plot(q, f["alpha_x"] * float(per["depth"].mean()) + lam * q, "k-",
                label=f"alpha_x = {f['alpha_x'] / 1e6:.3g} N/cm^3, lambda = {lam:.3g}")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("rho_c v^2 [Pa]")
        ax.set_ylabel("F / A [Pa]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.table = pd.concat(tables, ignore_index=True)
    return fig
