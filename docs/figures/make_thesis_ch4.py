"""Make the rigid-caster (shopping trolley) figures of takacs2005thesis, ch. 4, by continuation.

Run from the repository root in the project venv: ``python docs/figures/make_thesis_ch4.py`` (about a
minute). Writes the PNGs beside this file and prints the numbers quoted in README.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from shimmy_ros.analysis.branch import STABLE_STYLE, UNSTABLE_STYLE, plot_branches
from shimmy_ros.analysis.collocation import CollocationMesh
from shimmy_ros.analysis.continuation import (
    ContinuationSettings,
    continue_folds,
    continue_hopf,
    continue_orbits,
    orbit_from_simulation,
)
from shimmy_ros.analysis.criticality import hopf_cycle_amplitudes
from shimmy_ros.analysis.hopf_points import locate_hopf
from shimmy_ros.models import create_model

HERE = Path(__file__).resolve().parent
ISOLA_DAMPING = 0.2688349  # N s/m, the thesis' isola-birth damping at 5 m/s
SETTINGS = ContinuationSettings(max_points=300)
STATES = ["kingpin_displacement", "caster_angle", "caster_rate"]


def trolley(**overrides):
    """Return the thesis' trolley (parameter set takacs2005_trolley) with ``overrides``."""
    return create_model("rigid_caster", parameter_set="takacs2005_trolley", overrides=overrides)


def undamped() -> None:
    """Figs 24-26 (normal form (111)-(112)) against Figs 29-31 (AUTO): the unstable branch from l_cr."""
    branches, extra = [], []
    for speed in (5.0, 0.1):
        model = trolley(towing_speed=speed)
        branch = continue_orbits(model, "caster_length", 0.03, 0.35, settings=ContinuationSettings(ds=0.002))
        branches.append(branch)
        hopf = branch.points[0]
        form = hopf_cycle_amplitudes(model, "caster_length", hopf.param, 2 * math.pi / hopf.period)
        ls = np.linspace(hopf.param, 0.35, 200)
        curves = {k: c * np.sqrt(ls - hopf.param) for k, c in form["coefficients"].items()}
        extra.append((ls, curves, f"normal form (111)-(112), v = {speed:g} m/s"))
        a_q = np.interp(0.25, branch.column("param"), branch.column("amplitude_kingpin_displacement"))
        peak = max(branch.points, key=lambda p: p.amplitudes["caster_angle"])
        print(
            f"undamped v={speed}: HB l={hopf.param:.6f} m, omega={2 * math.pi / hopf.period:.4f} rad/s, "
            f"l1={form['l1']:.4g}; peak A_psi={peak.amplitudes['caster_angle']:.4f} rad "
            f"at l={peak.param:.4f}; A_q(0.25 m)={a_q:.4f} m"
        )
    plot_branches(
        branches,
        HERE / "thesis_ch4_figs24_31_undamped.png",
        states=STATES,
        title="rigid caster, k = 0: unstable cycles from l_cr, v = 5 and 0.1 m/s (thesis Figs 24-26, 29-31)",
        extra=extra,
    )


def damped() -> None:
    """Figs 37-39: k = 0.2 N s/m, v = 5 m/s: the unstable branch folds and returns stable."""
    branch = continue_orbits(trolley(lateral_damping=0.2), "caster_length", 0.005, 2.0, settings=SETTINGS)
    fold = branch.special("LP")[0]
    print(
        f"k=0.2: HB l={branch.points[0].param:.5f} m; LP l={fold.param:.5f} m, "
        f"A_q={fold.amplitudes['kingpin_displacement']:.3f} m, "
        f"A_psi={fold.amplitudes['caster_angle']:.4f} rad, A_psi'={fold.amplitudes['caster_rate']:.2f} rad/s"
    )
    plot_branches(
        [branch],
        HERE / "thesis_ch4_figs37_39_damped.png",
        states=STATES,
        title="rigid caster, k = 0.2 N s/m, v = 5 m/s: fold of cycles (thesis Figs 37-39)",
    )


def isola() -> None:
    """Figs 40-47: at the birth damping the branch pinches; above it an isola separates."""
    # Exactly at the birth damping the branch passes its own pinch point (BP) and would circle for ever.
    at_birth = continue_orbits(
        trolley(lateral_damping=ISOLA_DAMPING),
        "caster_length",
        0.005,
        1.5,
        settings=ContinuationSettings(max_points=90),
    )
    above = trolley(lateral_damping=0.35)
    left = continue_orbits(above, "caster_length", 0.005, 1.5, settings=SETTINGS)
    start = above.with_params(caster_length=0.3)
    samples, period = orbit_from_simulation(
        start, start.initial_state(caster_angle=1.4), 20.0, CollocationMesh(SETTINGS.ntst, SETTINGS.ncol)
    )
    island = continue_orbits(
        start,
        "caster_length",
        0.005,
        1.5,
        start=(samples, period),
        settings=ContinuationSettings(max_points=300, ds_max=0.1),
    )
    print(
        "isola: at k*="
        + str(ISOLA_DAMPING)
        + " special points "
        + ", ".join(f"{p.point_type} {p.param:.4f}" for p in at_birth.points if p.point_type)
        + f"; k=0.35 left branch folds at {[round(p.param, 5) for p in left.special('LP')]}, isola "
        + f"{island.status} with folds at {[round(p.param, 5) for p in island.special('LP')]}"
    )
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    for ax, branches, title in (
        (axes[0], [at_birth], f"k = {ISOLA_DAMPING} N s/m: the branch pinches (Figs 40-42)"),
        (axes[1], [left, island], "k = 0.35 N s/m: branch from the Hopf point and the isola (Figs 45-50)"),
    ):
        for branch in branches:
            x = branch.column("param")
            y = branch.column("amplitude_kingpin_displacement")
            stable = branch.column("stable").astype(bool)
            for i in range(len(x) - 1):
                ax.plot(x[i : i + 2], y[i : i + 2], **(STABLE_STYLE if stable[i + 1] else UNSTABLE_STYLE))
            for p in branch.points:
                if p.point_type in ("HB", "LP", "BP"):
                    ax.plot(p.param, p.amplitudes["kingpin_displacement"], "ko", markersize=3)
                    ax.annotate(p.point_type, (p.param, p.amplitudes["kingpin_displacement"]), fontsize=7)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("caster_length [m]")
        ax.set_ylabel("A kingpin_displacement [m]")
        ax.grid(alpha=0.3)
    fig.savefig(HERE / "thesis_ch4_figs40_50_isola.png", dpi=120)
    plt.close(fig)


def stability_map() -> None:
    """Fig 54: linear boundary and folds of cycles over (v, l) at the isola-birth damping."""
    bounds = {"caster_length": (0.003, 3.0), "towing_speed": (0.1, 8.0)}
    model = trolley(lateral_damping=ISOLA_DAMPING)
    fig, ax = plt.subplots(figsize=(7, 4.6), layout="constrained")
    hopf = locate_hopf(model, "caster_length", 0.005, 0.2)[0]
    for direction in (1, -1):
        curve = continue_hopf(model, hopf, "caster_length", "towing_speed", bounds, direction=direction)
        ax.plot(
            curve.p2,
            curve.p1,
            color="black",
            linewidth=1.5,
            label="Hopf (linear boundary)" if direction > 0 else None,
        )
    l_cr_undamped = locate_hopf(trolley(), "caster_length", 0.005, 0.2)[0].param
    ax.axhline(l_cr_undamped, color="0.5", linestyle=":", label=f"k = 0: l_cr = {l_cr_undamped:.5f} m")
    starts = []
    for speed in (1.0, 6.0):
        at = model.with_params(towing_speed=speed)
        branch = continue_orbits(at, "caster_length", 0.003, 2.5, settings=SETTINGS)
        starts += [(at, fold) for fold in branch.special("LP")]
    births = []
    for at, fold in starts:
        for direction in (1, -1):
            curve = continue_folds(
                at,
                fold,
                "caster_length",
                "towing_speed",
                bounds,
                direction=direction,
                max_points=120,
                settings=SETTINGS,
            )
            ax.plot(curve.p2, curve.p1, color="tab:blue", linewidth=1.2)
            births += [(curve.p1[i], curve.p2[i]) for i in curve.extrema]
            print(
                f"fold curve from v={float(at.params['towing_speed']):g}, l={fold.param:.5f}, "
                f"direction {direction}: {curve.status}"
            )
    for l_b, v_b in births:
        ax.plot(v_b, l_b, "ro")
        ax.annotate(
            f"isola birth\nv = {v_b:.4f} m/s, l = {l_b:.5f} m",
            (v_b, l_b),
            fontsize=7,
            xytext=(5, -22),
            textcoords="offset points",
        )
        print(f"isola birth on a fold curve: v = {v_b:.5f} m/s, l = {l_b:.5f} m")
    ax.plot([], [], color="tab:blue", label="folds of cycles")
    ax.set_xlim(0, 8)
    ax.set_ylim(0, 0.1)
    ax.set_xlabel("towing_speed [m/s]")
    ax.set_ylabel("caster_length [m]")
    ax.set_title(
        f"rigid caster, k = {ISOLA_DAMPING} N s/m: linear boundary and folds (thesis Fig 54)", fontsize=9
    )
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    fig.savefig(HERE / "thesis_ch4_fig54_map.png", dpi=120)
    plt.close(fig)


def folds_over_damping() -> None:
    """Fig 55 (folds over damping at 5 m/s): the neck's fold curve in (k, l), its turn the isola birth."""
    model = trolley(lateral_damping=0.3)
    branch = continue_orbits(model, "caster_length", 0.005, 2.5, settings=SETTINGS)
    bounds = {"caster_length": (0.003, 3.0), "lateral_damping": (0.0, 1.0)}
    fig, ax = plt.subplots(figsize=(7, 4.6), layout="constrained")
    for direction in (1, -1):
        curve = continue_folds(
            model, branch.special("LP")[0], "caster_length", "lateral_damping", bounds, direction=direction,
            max_points=150, settings=SETTINGS,
        )  # fmt: skip
        ax.plot(curve.p2, curve.p1, color="tab:blue", linewidth=1.2)
        for i in curve.extrema:
            ax.plot(curve.p2[i], curve.p1[i], "ro")
            ax.annotate(f"k = {curve.p2[i]:.7f} N s/m, l = {curve.p1[i]:.5f} m", (curve.p2[i], curve.p1[i]),
                        fontsize=7, xytext=(6, -4), textcoords="offset points")  # fmt: skip
            print(f"fold curve over damping turns at k = {curve.p2[i]:.7f} N s/m, l = {curve.p1[i]:.5f} m")
        print(f"fold curve over damping, direction {direction}: {curve.status}")
    hopf = locate_hopf(model, "caster_length", 0.005, 0.2)[0]
    for direction in (1, -1):
        h = continue_hopf(model, hopf, "caster_length", "lateral_damping", bounds, direction=direction)
        ax.plot(
            h.p2,
            h.p1,
            color="black",
            linewidth=1.5,
            label="Hopf (linear boundary)" if direction > 0 else None,
        )
    ax.axvline(ISOLA_DAMPING, color="0.5", linestyle=":", label=f"thesis isola birth k = {ISOLA_DAMPING}")
    ax.plot([], [], color="tab:blue", label="folds of cycles")
    ax.set_xlabel("lateral_damping [N s/m]")
    ax.set_ylabel("caster_length [m]")
    ax.set_yscale("log")
    ax.set_title(
        "rigid caster, v = 5 m/s: folds of cycles over the king-pin damping (thesis Fig 55)", fontsize=9
    )
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    fig.savefig(HERE / "thesis_ch4_fig55_folds_over_damping.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    undamped()
    damped()
    isola()
    stability_map()
    folds_over_damping()
