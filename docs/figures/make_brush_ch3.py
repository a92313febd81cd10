"""Make the brush-tyre figures of beregi2019brush (Figs 7-10) and the delayed-tyre maps of the thesis, ch. 3.

Run from the repository root in the project venv: ``python docs/figures/make_brush_ch3.py`` (several
minutes on 2 cores). Writes the PNGs beside this file and prints the numbers quoted in
README_brush_ch3.md.

* beregi2019brush Figs 7, 8, 10: branches of periodic orbits of ``brush_sliding`` (parameter set
  beregi_table1) over the towing speed by shooting (:func:`continue_by_shooting`), one branch per Hopf
  point, with the cone of the non-smooth normal form (102) as a dotted tangent.
* beregi2019brush Fig 9: stability charts (V, l) of the damped brush tyre for b_t = 0.2, 0.61, 2 N m s
  (the paper gives no values), with the undamped boundaries (analytic, (56) and Re D = 0) as thin lines.
* takacs2005thesis Figs 6, 7, 9: stability maps of ``delayed_tyre`` in the thesis' dimensionless
  (V, L) for relative damping D; Fig 9 adds boundary points found by simulation.

The thesis' characteristic function (35) depends only on V = v / (2 a alpha), L = l / a and
D = p alpha / 2 (p = c_d / c), alpha^2 = c (2a^3/3 + 2 a l^2) / theta_A (27). With theta_A fixed
(takacs2005_tyre) alpha changes with l by a factor 4 over the map, so a chart in SI at fixed c_d is
not a chart at fixed D. The maps are therefore computed at fixed alpha = alpha_0 (the set's value at
l = 0.023 m): yaw_inertia = 0 and mass / cg_inertia chosen so that J_A(l) = theta_A (a^2/3 + l^2) /
(a^2/3 + l_0^2) (= theta_A at l_0). Then v = 2 a alpha_0 V, l = a L, c_d = 2 D c / alpha_0 are
linear maps; :func:`invariance_check` confirms that the set's own theta_A, with v and c_d scaled by
alpha(l), gives the same dimensionless roots.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import brentq

from shimmy_ros.analysis.chart_files import CRITICALITY_COLORS, UNSTABLE_COLOR
from shimmy_ros.analysis.charts import compute_chart, rightmost_at
from shimmy_ros.analysis.hopf_boundaries import hopf_curve, normal_form_at
from shimmy_ros.analysis.hopf_points import locate_hopf
from shimmy_ros.analysis.shooting import continue_by_shooting
from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.models import create_model

HERE = Path(__file__).resolve().parent
STABLE = {"color": "#1f5fbf", "linestyle": "-", "linewidth": 1.6}  # paper: blue stable
UNSTABLE = {"color": "#c0392b", "linestyle": "--", "linewidth": 1.6}  # red unstable
NODES = 40  # patch intervals of the brush model for the branches (default 20: see brush_fig7)


# ----------------------------------------------------------------------------- brush tyre branches
def brush(**overrides):
    """Return the brush tyre with partial sliding, parameter set beregi_table1, with ``overrides``."""
    return create_model("brush_sliding", parameter_set="beregi_table1", overrides=overrides)


def cone(model, hopf):
    """Return the normal-form slope (102) [rad s/m] at a Hopf point of ``model`` over towing_speed."""
    form = normal_form_at(model.with_params(towing_speed=hopf.param), hopf.omega)
    return form["slope"], form["delta"]


def branches_for(model, hopfs, ranges, max_points=120):
    """Continue one branch per (Hopf point, (lo, hi)); print each and return [(hopf, branch, slope)]."""
    out = []
    for hopf, (lo, hi) in zip(hopfs, ranges, strict=True):
        clock = time.perf_counter()
        try:
            branch = continue_by_shooting(
                model, "towing_speed", lo, hi, hopf_near=hopf.param, max_points=max_points
            )
        except Exception as exc:  # noqa: BLE001 - report and go on (see README: first-cycle failures)
            print(f"  HB V={hopf.param:.5f}: continuation raised {type(exc).__name__}: {exc}")
            continue
        started = branch.points[0]
        if started.point_type != "HB" or abs(started.param - hopf.param) > 1e-6 * hopf.param:
            # continue_by_shooting scans [lo, hi] with 41 samples only and silently takes the nearest
            # Hopf point it resolved: refuse a branch that started elsewhere.
            print(f"  HB V={hopf.param:.5f}: the branch started at V={started.param:.5f} instead; dropped")
            continue
        if len(branch.points) < 2:
            print(f"  HB V={hopf.param:.5f}: no orbit ({branch.status[:100]})")
            continue
        slope, delta = cone(model, hopf)
        amps = branch.column("amplitude_caster_angle")
        params = branch.column("param")
        end = branch.points[-1]
        folds = [
            f"{p.param:.5f} m/s (A = {p.amplitudes['caster_angle']:.4f} rad)" for p in branch.special("LP")
        ]
        print(
            f"  HB V={hopf.param:.5f} m/s omega={hopf.omega:.3f} rad/s delta={delta:.4g} "
            f"({'sub' if delta > 0 else 'super'}critical) cone slope={slope:.4f} rad s/m; "
            f"{len(branch.points)} orbits in {time.perf_counter() - clock:.1f} s; "
            f"first orbit V={params[1]:.5f} A={amps[1]:.5f} (cone: V={hopf.param + amps[1] / slope:.5f}); "
            f"folds {folds or 'none'}; max A={amps.max():.4g} rad at V={params[np.argmax(amps)]:.4f}; "
            f"end V={end.param:.5f} A={end.amplitudes['caster_angle']:.4g}; status: {branch.status[:90]}"
        )
        out.append((hopf, branch, slope))
    return out


def draw_cones(ax, model, hopfs, top):
    """Every Hopf point (black dot) with its normal-form cone (102) up to amplitude ``top`` (dotted)."""
    for hopf in hopfs:
        slope, _ = cone(model, hopf)
        amp = np.array([0.0, top])
        ax.plot(hopf.param + amp / slope, amp, color="0.2", linestyle=":", linewidth=1.0)
        ax.plot(hopf.param, 0.0, "ko", markersize=3)


def draw_branches(ax, results):
    """Amplitude of psi over V: stable solid blue, unstable dashed red, folds marked."""
    for _hopf, branch, _slope in results:
        x = branch.column("param")
        y = branch.column("amplitude_caster_angle")
        stable = branch.column("stable").astype(bool)
        for i in range(len(x) - 1):
            ax.plot(x[i : i + 2], y[i : i + 2], **(STABLE if stable[i + 1] else UNSTABLE))
        for p in branch.special("LP"):
            ax.plot(p.param, p.amplitudes["caster_angle"], "ko", markersize=3)
    ax.plot([], [], label="stable cycles", **STABLE)
    ax.plot([], [], label="unstable cycles", **UNSTABLE)
    ax.plot([], [], color="0.2", linestyle=":", label="normal-form cone (102)")
    ax.set_xlabel("towing speed V [m/s]")
    ax.set_ylabel("caster-angle amplitude [rad]")
    ax.grid(alpha=0.3)


def brush_fig7() -> None:
    """Fig 7: l = 0.02 m, b_t = 0: the violent-shimmy branch from V_cr = 0.1556 m/s and the lower lobes."""
    model = brush(caster_length=0.02, patch_nodes=NODES)
    hopfs = locate_hopf(model, "towing_speed", 0.028, 0.2, samples=241)
    print("Fig 7 (l = 0.02 m, b_t = 0): Hopf points " + ", ".join(f"{h.param:.5f}" for h in hopfs))
    # One branch per unstable lobe, from its right (supercritical) Hopf point: it folds and returns to
    # the lobe's left Hopf point (checked once from both ends, see README); the top lobe has no right end.
    wanted = {0.04124: (0.028, 0.05), 0.05994: (0.028, 0.07), 0.10992: (0.04, 0.16), 0.15558: (0.06, 0.5)}
    chosen = [min(hopfs, key=lambda h, v=v: abs(h.param - v)) for v in wanted]
    results = branches_for(model, chosen, list(wanted.values()))
    # The same main branch on the default 20-interval patch, for the resolution statement.
    coarse = branches_for(brush(caster_length=0.02), [chosen[-1]], [wanted[0.15558]])
    for hopf, branch, _ in results + coarse:
        if hopf.param > 0.15:
            stable = branch.column("stable").astype(bool)
            x, y = branch.column("param")[stable], branch.column("amplitude_caster_angle")[stable]
            order = np.argsort(x)
            print(
                f"  main branch ({int(branch.fixed['patch_nodes'])} patch intervals): stable amplitude "
                f"{np.interp(0.35, x[order], y[order]):.4f} rad at V = 0.35 m/s (paper: near pi/2)"
            )
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), layout="constrained")
    draw_branches(axes[0], results)
    draw_cones(axes[0], model, hopfs, 0.05)
    axes[0].axhline(math.pi / 2, color="0.5", linewidth=0.8)
    axes[0].annotate("pi/2", (0.25, math.pi / 2), fontsize=7, xytext=(0, -10), textcoords="offset points")
    axes[0].set_xlim(0.02, 0.5)
    axes[0].set_ylim(0, 1.65)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[0].set_title("l = 0.02 m, b_t = 0: whole branch (beregi2019brush Fig 7)", fontsize=9)
    draw_branches(axes[1], results)
    draw_cones(axes[1], model, hopfs, 0.03)
    if coarse:
        x = coarse[0][1].column("param")
        y = coarse[0][1].column("amplitude_caster_angle")
        axes[1].plot(x, y, color="0.6", linewidth=0.8, label="main branch, 20 patch intervals")
    axes[1].set_xlim(0.028, 0.17)
    axes[1].set_ylim(0, 0.17)
    axes[1].legend(fontsize=7, loc="upper left")
    axes[1].set_title(f"zoom: lobes from the lower Hopf points ({NODES} patch intervals)", fontsize=9)
    fig.savefig(HERE / "brush_fig7_l002_undamped.png", dpi=120)
    plt.close(fig)


def brush_fig8() -> None:
    """Fig 8: l = 0.2 m, b_t = 0: micro-shimmy, amplitudes of a few 1e-3 rad."""
    model = brush(caster_length=0.2, patch_nodes=NODES)
    hopfs = locate_hopf(model, "towing_speed", 0.17, 0.9, samples=146)
    print("Fig 8 (l = 0.2 m, b_t = 0): Hopf points " + ", ".join(f"{h.param:.5f}" for h in hopfs))
    # One branch per lobe from its right Hopf point, and the top lobe from its left one as well; ranges
    # narrow enough for continue_by_shooting's 41-sample Hopf scan to resolve the lobes.
    wanted = {0.20705: (0.15, 0.31), 0.32188: (0.17, 0.42), 0.4912: (0.34, 0.9), 0.72583: (0.4, 0.9)}
    chosen = [min(hopfs, key=lambda h, v=v: abs(h.param - v)) for v in wanted]
    results = branches_for(model, chosen, list(wanted.values()))
    fig, ax = plt.subplots(figsize=(7.5, 4.6), layout="constrained")
    draw_branches(ax, results)
    draw_cones(ax, model, hopfs, 0.004)
    ax.axhline(5e-3, color="0.5", linewidth=0.8)
    ax.annotate(
        "5e-3 rad (paper's bound)", (0.18, 5e-3), fontsize=7, xytext=(0, 3), textcoords="offset points"
    )
    ax.set_xlim(0.15, 0.8)
    ax.set_ylim(0, 0.009)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(
        f"brush tyre, l = 0.2 m, b_t = 0: micro-shimmy (beregi2019brush Fig 8), {NODES} patch intervals",
        fontsize=9,
    )
    fig.savefig(HERE / "brush_fig8_l02_undamped.png", dpi=120)
    plt.close(fig)


def brush_fig10() -> None:
    """Fig 10: l = 0.02 m, b_t = 0.61 N m s: one unstable lobe, bistable below it."""
    model = brush(caster_length=0.02, yaw_damping=0.61, patch_nodes=NODES)
    hopfs = locate_hopf(model, "towing_speed", 0.05, 1.0, samples=96)
    print("Fig 10 (l = 0.02 m, b_t = 0.61 N m s): Hopf points " + ", ".join(f"{h.param:.5f}" for h in hopfs))
    # One branch from the upper Hopf point runs through the fold back to the lower one.
    upper = max(hopfs, key=lambda h: h.param)
    results = branches_for(model, [upper], [(0.1, 0.8)])
    fig, ax = plt.subplots(figsize=(7.5, 4.6), layout="constrained")
    draw_branches(ax, results)
    draw_cones(ax, model, hopfs, 0.05)
    ax.set_xlim(0.1, 0.8)
    ax.set_ylim(0, 0.1)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(
        f"brush tyre, l = 0.02 m, b_t = 0.61 N m s (beregi2019brush Fig 10), {NODES} patch intervals",
        fontsize=9,
    )
    fig.savefig(HERE / "brush_fig10_l002_damped.png", dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------- brush tyre charts
def undamped_brush_boundaries():
    """Return [(V, l)] pieces of the undamped Hopf boundaries (analytic: (56) and Re D(i omega) = 0)."""
    p = brush().params
    pieces = []
    for n in range(1, 40):
        alpha = np.linspace(2 * (n - 1) * math.pi + 1e-3, 2 * n * math.pi - 1e-3, 4000)
        l, v, _ = hopf_curve(
            alpha,
            p["contact_half_length"],
            p["tyre_stiffness"],
            mass=p["mass"],
            cg_inertia=p["cg_inertia"],
            cg_ratio=p["cg_ratio"],
        )
        pieces.append((v, l))
    return pieces


def brush_fig9() -> None:
    """Fig 9: stability charts (V, l) of the brush tyre with king-pin damping b_t."""
    dampings = (0.2, 0.61, 2.0)
    undamped = undamped_brush_boundaries()
    fig, axes = plt.subplots(1, len(dampings), figsize=(15, 5), sharey=True, layout="constrained")
    for ax, bt in zip(axes, dampings, strict=True):
        clock = time.perf_counter()
        chart = compute_chart(
            "brush_sliding",
            GridAxis("towing_speed", 0.02, 1.0, 40),
            GridAxis("caster_length", 0.001, 0.3, 40),
            parameter_set="beregi_table1",
            fixed={"yaw_damping": bt},
            workers=2,
            quiet=True,
        )
        unstable = np.where(np.isfinite(chart.max_real), (chart.max_real >= 0).astype(float), np.nan)
        ax.pcolormesh(
            chart.x, chart.y, unstable, cmap=matplotlib.colors.ListedColormap(["white", UNSTABLE_COLOR]),
            vmin=0, vmax=1, shading="nearest",
        )  # fmt: skip
        for v, l in undamped:
            ax.plot(v, l, color="0.35", linewidth=0.5)
        kinds = {}
        for b in chart.boundaries:
            ax.scatter(b.x, b.y, c=[CRITICALITY_COLORS[k] for k in b.criticality], s=5, linewidths=0)
            for k in b.criticality:
                kinds[k] = kinds.get(k, 0) + 1
        # the unstable islands: their speed and caster-length extent
        islands = [(b.x.min(), b.x.max(), b.y.min(), b.y.max()) for b in chart.boundaries if b.x.size > 3]
        print(
            f"Fig 9 b_t = {bt} N m s: {time.perf_counter() - clock:.0f} s, stable on "
            f"{100 * chart.stable.mean():.1f} % of the grid, {len(chart.boundaries)} boundary curves, "
            f"points by criticality {kinds}; curve extents (V, l): "
            + "; ".join(f"V {a:.3f}-{b:.3f}, l {c:.3f}-{d:.3f}" for a, b, c, d in islands)
            + (f"; notes {chart.notes}" if chart.notes else "")
        )
        for kind, color in CRITICALITY_COLORS.items():
            ax.plot([], [], "o", color=color, markersize=4, label=kind)
        ax.plot([], [], color="0.35", linewidth=0.5, label="undamped boundaries")
        ax.set_xlim(0.02, 1.0)
        ax.set_ylim(0.001, 0.3)
        ax.set_xlabel("towing speed V [m/s]")
        ax.set_title(f"b_t = {bt} N m s", fontsize=9)
    axes[0].set_ylabel("caster length l [m]")
    axes[0].legend(fontsize=7, loc="upper right", title="Hopf boundary", title_fontsize=7)
    fig.suptitle("brush tyre (beregi_table1) with king-pin damping: stability charts (beregi2019brush Fig 9)")
    fig.savefig(HERE / "brush_fig9_damped_charts.png", dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------- thesis ch. 3
THESIS = create_model("delayed_tyre", parameter_set="takacs2005_tyre").params
A_HALF = THESIS["contact_half_length"]
STIFF = THESIS["tyre_stiffness"]
L0 = THESIS["caster_length"]
ALPHA0 = math.sqrt(STIFF * (2 * A_HALF**3 / 3 + 2 * A_HALF * L0**2) / THESIS["yaw_inertia"])
# J_A = cg_inertia + mass l^2 with alpha(l) = ALPHA0 for every l
MASS = 2 * A_HALF * STIFF / ALPHA0**2
CG_INERTIA = 2 * STIFF * A_HALF**3 / (3 * ALPHA0**2)
V_SCALE = 2 * A_HALF * ALPHA0  # v [m/s] = V_SCALE * V
FIXED_ALPHA = {"yaw_inertia": 0.0, "mass": MASS, "cg_inertia": CG_INERTIA, "cg_ratio": 1.0}


def tyre_damping_for(d: float) -> float:
    """c_d [N s/m^2] = 2 D c / alpha_0 (thesis (29), (30))."""
    return 2 * d * STIFF / ALPHA0


def thesis_model(d: float, **extra):
    """Return delayed_tyre at relative damping ``d`` with alpha fixed at ALPHA0 (see the module docstring)."""
    return create_model(
        "delayed_tyre",
        parameter_set="takacs2005_tyre",
        overrides={**FIXED_ALPHA, "tyre_damping": tyre_damping_for(d), **extra},
    )


def thesis_chart(d: float, nv: int = 60, nl: int = 60):
    """Chart over (V, L) in SI: towing_speed = V_SCALE V, caster_length = a L."""
    return compute_chart(
        "delayed_tyre",
        GridAxis("towing_speed", 0.01 * V_SCALE, 0.2 * V_SCALE, nv),
        GridAxis("caster_length", 0.0, 2.5 * A_HALF, nl),
        parameter_set="takacs2005_tyre",
        fixed={**FIXED_ALPHA, "tyre_damping": tyre_damping_for(d)},
        workers=2,
        quiet=True,
    )


def invariance_check() -> None:
    """Check that the set's own theta_A, with v and c_d scaled by alpha(l), gives the same lambda / alpha."""
    worst = 0.0
    for vv, ll, d in ((0.05, 0.5, 0.0), (0.1, 1.5, 0.02), (0.15, 2.4, 0.05)):
        fixed = thesis_model(d, towing_speed=vv * V_SCALE, caster_length=ll * A_HALF)
        alpha_l = math.sqrt(
            STIFF * (2 * A_HALF**3 / 3 + 2 * A_HALF * (ll * A_HALF) ** 2) / THESIS["yaw_inertia"]
        )
        own = create_model(
            "delayed_tyre",
            parameter_set="takacs2005_tyre",
            overrides={
                "towing_speed": 2 * A_HALF * alpha_l * vv,
                "caster_length": ll * A_HALF,
                "tyre_damping": 2 * d * STIFF / alpha_l,
            },
        )
        r1 = np.asarray(fixed.characteristic_roots())[:3] / ALPHA0
        r2 = np.asarray(own.characteristic_roots())[:3] / alpha_l
        worst = max(worst, float(np.max(np.abs(r1 - r2) / np.abs(r2))))
    print(
        f"thesis ch. 3 mapping: alpha_0 = {ALPHA0:.4f} 1/s ({ALPHA0 / 2 / math.pi:.4f} Hz), "
        f"v = {V_SCALE:.5f} m/s * V, l = {A_HALF} m * L, c_d = {2 * STIFF / ALPHA0:.1f} N s/m^2 * D; "
        f"J_A(l) = {CG_INERTIA:.5f} + {MASS:.3f} l^2 kg m^2; roots lambda/alpha with the set's theta_A "
        f"and alpha(l)-scaled v, c_d agree to {worst:.1e} relative (3 points)"
    )


def draw_thesis(ax, chart, color="black", fill=True, label=None, s=3):
    """Draw a chart in (V, L): unstable shaded, boundary points."""
    vv, ll = chart.x / V_SCALE, chart.y / A_HALF
    if fill:
        unstable = np.where(np.isfinite(chart.max_real), (chart.max_real >= 0).astype(float), np.nan)
        ax.pcolormesh(
            vv, ll, unstable, cmap=matplotlib.colors.ListedColormap(["white", UNSTABLE_COLOR]),
            vmin=0, vmax=1, shading="nearest",
        )  # fmt: skip
    for k, b in enumerate(chart.boundaries):
        ax.scatter(
            b.x / V_SCALE, b.y / A_HALF, color=color, s=s, linewidths=0, label=label if k == 0 else None
        )


def unstable_lobes(chart):
    """Return (L range, V range, frequency omega/alpha range) of each traced boundary curve."""
    return [
        (b.y.min() / A_HALF, b.y.max() / A_HALF, b.x.min() / V_SCALE, b.x.max() / V_SCALE,
         b.omega.min() / ALPHA0, b.omega.max() / ALPHA0)
        for b in chart.boundaries if b.x.size > 3
    ]  # fmt: skip


def thesis_fig6_fig7() -> dict:
    """Figs 6 (D = 0, with omega / alpha) and 7 (D = 0 ... 0.06); return the charts by D."""
    charts = {}
    for d in (0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06):
        clock = time.perf_counter()
        n = 60 if d in (0.0, 0.02) else 50  # Figs 6 and 9 finer; the other D of Fig 7 coarser (run time)
        charts[d] = thesis_chart(d, n, n)
        c = charts[d]
        lobes = unstable_lobes(c)
        rightmost = max(lobes, key=lambda z: z[3]) if lobes else None
        print(
            f"thesis D = {d:.2f} (c_d = {tyre_damping_for(d):.1f} N s/m^2): "
            f"{time.perf_counter() - clock:.0f} s, "
            f"unstable on {100 * (1 - c.stable.mean()):.1f} % of the (V, L) grid, {len(c.boundaries)} curves"
            + (
                f"; largest-V curve: L {rightmost[0]:.3f}-{rightmost[1]:.3f}, "
                f"V {rightmost[2]:.4f}-{rightmost[3]:.4f}, omega/alpha {rightmost[4]:.3f}-{rightmost[5]:.3f}"
                if rightmost
                else ""
            )
            + (f"; notes {c.notes}" if c.notes else "")
        )
    # Fig 6: undamped map with the boundary frequencies
    c0 = charts[0.0]
    fig, (axf, ax) = plt.subplots(
        2, 1, figsize=(6.6, 7.4), sharex=True, gridspec_kw={"height_ratios": [1.3, 3]}, layout="constrained"
    )
    draw_thesis(ax, c0)
    for b in c0.boundaries:
        axf.scatter(b.x / V_SCALE, b.omega / ALPHA0, color="black", s=3, linewidths=0)
    # the undamped l = a line: omega / alpha = 2a sqrt(2ka/(3 J_A)) / alpha at L = 1
    ja1 = CG_INERTIA + MASS * A_HALF**2
    w1 = 2 * A_HALF * math.sqrt(2 * STIFF * A_HALF / (3 * ja1)) / ALPHA0
    print(f"thesis Fig 6: L = 1 is a neutral Hopf line at every V with omega/alpha = {w1:.4f}")
    axf.set_ylabel("omega / alpha on the boundary")
    axf.grid(alpha=0.3)
    ax.set_xlabel("V = v / (2 a alpha)")
    ax.set_ylabel("L = l / a")
    ax.set_xlim(0.01, 0.2)
    ax.set_ylim(0, 2.5)
    axf.set_title("delayed elastic tyre, D = 0: stability map (takacs2005thesis ch. 3, Fig 6)", fontsize=9)
    fig.savefig(HERE / "thesis_ch3_fig6_undamped.png", dpi=120)
    plt.close(fig)
    # Fig 7: boundaries for D = 0 ... 0.06
    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(charts)))
    for (d, c), col in zip(charts.items(), colors, strict=True):
        draw_thesis(ax, c, color=col, fill=False, label=f"D = {d:.2f}", s=2)
    ax.set_xlabel("V = v / (2 a alpha)")
    ax.set_ylabel("L = l / a")
    ax.set_xlim(0.01, 0.2)
    ax.set_ylim(0, 2.5)
    ax.legend(fontsize=7, loc="upper right", markerscale=3)
    ax.set_title("delayed elastic tyre: stability boundaries for D = 0 ... 0.06 (thesis Fig 7)", fontsize=9)
    fig.savefig(HERE / "thesis_ch3_fig7_damping.png", dpi=120)
    plt.close(fig)
    return charts


def growth_rate(model, duration: float) -> float:
    """Growth rate [1/s] of the caster-angle envelope after a small caster-rate kick from straight rolling."""
    x0 = model.apply_yaw_rate_kick(model.initial_state(), 1e-3)
    traj, _ = model.simulate_run(x0, duration)
    psi = traj.x[:, model.state_index("caster_angle")]
    t = traj.t
    a = np.abs(psi)
    peak = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) + 1
    keep = peak[t[peak] > duration / 3]
    return float(np.polyfit(t[keep], np.log(a[keep]), 1)[0])


def thesis_fig9(chart) -> None:
    """Fig 9: D = 0.02 map with boundary points from simulation (zero growth of the envelope)."""
    d = 0.02
    found = []
    clock = time.perf_counter()
    for big_l in (0.3, 0.6, 1.5, 2.2):
        line = np.linspace(0.012, 0.2, 95)
        base = thesis_model(d, caster_length=big_l * A_HALF, nonlinear_kinematics=0.0, patch_nodes=32)
        re = rightmost_at(base, towing_speed=line * V_SCALE)["max_real"]
        for i in np.flatnonzero(np.sign(re[:-1]) != np.sign(re[1:])):
            lo, hi = line[i] - 0.002, line[i + 1] + 0.002

            def rate(vv, base=base):
                return growth_rate(base.with_params(towing_speed=vv * V_SCALE), duration=40.0)

            r_lo, r_hi = rate(lo), rate(hi)
            if np.sign(r_lo) == np.sign(r_hi):
                print(f"  L = {big_l}: simulation does not bracket V in [{lo:.4f}, {hi:.4f}]")
                continue
            for _ in range(10):
                mid = 0.5 * (lo + hi)
                r_mid = rate(mid)
                if np.sign(r_mid) == np.sign(r_lo):
                    lo, r_lo = mid, r_mid
                else:
                    hi = mid
            v_sim = 0.5 * (lo + hi)

            def real_at(vv, base=base):
                return float(rightmost_at(base, towing_speed=np.array([vv * V_SCALE]))["max_real"][0])

            v_root = brentq(real_at, line[i], line[i + 1], xtol=1e-10)
            found.append((v_sim, big_l))
            print(
                f"  L = {big_l}: simulated neutral speed V = {v_sim:.5f} (+-{hi - lo:.1e}); roots give "
                f"V = {v_root:.5f} (difference {100 * (v_sim - v_root) / v_root:+.2f} %)"
            )
    print(f"thesis Fig 9: {len(found)} simulated boundary points in {time.perf_counter() - clock:.0f} s")
    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    draw_thesis(ax, chart, color="tab:green", label="theoretical (roots of (35))")
    if found:
        ax.plot(
            *zip(*found, strict=True),
            "k^",
            markersize=6,
            label="simulation: envelope neither grows nor decays",
        )
    ax.set_xlabel("V = v / (2 a alpha)")
    ax.set_ylabel("L = l / a")
    ax.set_xlim(0.01, 0.2)
    ax.set_ylim(0, 2.5)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("delayed elastic tyre, D = 0.02: boundaries by simulation (thesis Fig 9)", fontsize=9)
    fig.savefig(HERE / "thesis_ch3_fig9_simulation.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    start = time.perf_counter()
    for step in (brush_fig7, brush_fig8, brush_fig10, brush_fig9):
        t0 = time.perf_counter()
        step()
        print(f"[{step.__name__}: {time.perf_counter() - t0:.0f} s]")
    t0 = time.perf_counter()
    invariance_check()
    charts = thesis_fig6_fig7()
    thesis_fig9(charts[0.02])
    print(f"[thesis ch. 3: {time.perf_counter() - t0:.0f} s]")
    print(f"total {time.perf_counter() - start:.0f} s")
