"""Draw the circuit schematic of ``docs/model.md`` (``docs/circuit.png``).

    .venv/bin/python docs/figures.py [OUT.png]

The figure is a hand-placed hydraulic schematic in the ISO 1219 spirit (matplotlib only,
no simulation): the two sides of the loop, the pump and motor rotating groups, the
charge circuit, the valves between the sides and the swash control, labelled with the
names ``docs/model.md`` uses.
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, FancyArrowPatch, Polygon, Rectangle, Arc  # noqa: E402

SIDE1 = "#c0392b"      # side 1: high in forward (alpha > 0)
SIDE2 = "#1f5fa8"      # side 2
CHARGE = "#2e8b57"     # charge node and its branches
CONTROL = "#8e44ad"    # servo control
DRAIN = "#555555"      # case / drain
LW = 2.0

Y1, Y2, YC = 6.5, 1.5, 4.0   # side 1 line, side 2 line, charge line


def line(ax, pts, color, lw=LW, ls="-", z=1):
    xs, ys = zip(*pts)
    ax.plot(xs, ys, color=color, lw=lw, ls=ls, solid_capstyle="round", zorder=z)


def dot(ax, x, y, color):
    ax.add_patch(Circle((x, y), 0.07, color=color, zorder=5))


def arrow(ax, a, b, color, lw=1.4, head=10):
    ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=head, color=color,
                                 lw=lw, zorder=6))


def tank(ax, x, y, w=0.36):
    """Open reservoir (case) symbol with its top edge centred at (x, y)."""
    line(ax, [(x - w / 2, y), (x - w / 2, y - 0.2), (x + w / 2, y - 0.2), (x + w / 2, y)],
         DRAIN, lw=1.6, z=4)


def hop(ax, x, y, color, r=0.13):
    """A vertical line at x hopping over a horizontal line at y."""
    ax.add_patch(Rectangle((x - 0.06, y - r), 0.12, 2 * r, color="white", zorder=3))
    ax.add_patch(Arc((x, y), 2 * r, 2 * r, theta1=-90, theta2=90, color=color, lw=LW,
                     zorder=4))


def machine(ax, x, y, r, outward, label, ports, variable):
    """Pump (triangles point out) or motor (triangles point in), bidirectional."""
    ax.add_patch(Circle((x, y), r, fill=False, lw=LW, color="k", zorder=4))
    ax.add_patch(Circle((x, y), r, color="white", zorder=3))
    h, w = 0.3 * r, 0.22 * r
    for s in (1, -1):
        if outward:
            tri = [(x - w, y + s * (r - h)), (x + w, y + s * (r - h)), (x, y + s * r)]
        else:
            tri = [(x - w, y + s * r), (x + w, y + s * r), (x, y + s * (r - h))]
        ax.add_patch(Polygon(tri, color="k", zorder=5))
    if variable:
        arrow(ax, (x - 1.25 * r, y - 1.0 * r), (x + 1.25 * r, y + 1.0 * r), "k", lw=1.6)
    top, bottom = ports
    ax.text(x + 0.12, y + r + 0.12, top, fontsize=9, fontweight="bold", zorder=6)
    ax.text(x + 0.12, y - r - 0.32, bottom, fontsize=9, fontweight="bold", zorder=6)
    ax.text(x, y - 0.05, label, ha="center", va="center", fontsize=8, zorder=6)


def check_valve(ax, x, y, up, color):
    """Check valve on a vertical line at x; flow direction up (True) or down."""
    s = 1 if up else -1
    ax.add_patch(Circle((x, y), 0.13, fill=False, lw=1.6, color=color, zorder=5))
    ax.add_patch(Circle((x, y), 0.13, color="white", zorder=4))
    seat = [(x - 0.2, y + s * 0.19), (x, y - s * 0.213), (x + 0.2, y + s * 0.19)]
    line(ax, seat, color, lw=1.6, z=5)


def relief(ax, x, y, up, color, w=0.5, h=0.7):
    """Relief valve box on a vertical line at x, flow direction up or down, spring right."""
    ax.add_patch(Rectangle((x - w / 2, y - h / 2), w, h, fill=True, fc="white", ec="k",
                           lw=1.4, zorder=4))
    s = 1 if up else -1
    arrow(ax, (x, y - s * h * 0.38), (x, y + s * h * 0.38), "k", lw=1.2, head=8)
    zx = [x + w / 2 + 0.04 * k for k in range(7)]
    zy = [y + (0.1 if k % 2 else -0.1) for k in range(7)]
    line(ax, list(zip(zx, zy)), "k", lw=1.0, z=4)
    ax.plot([x + w / 2 + 0.3, x + w / 2 + 0.38], [y + 0.16, y - 0.16], color="k", lw=1.0)


def orifice(ax, x, y, color):
    """Fixed orifice on a horizontal line through (x, y)."""
    ax.add_patch(Arc((x, y + 0.18), 0.5, 0.3, theta1=200, theta2=340, color=color, lw=1.5,
                     zorder=5))
    ax.add_patch(Arc((x, y - 0.18), 0.5, 0.3, theta1=20, theta2=160, color=color, lw=1.5,
                     zorder=5))


def orifice_v(ax, x, y, color):
    """Fixed orifice on a vertical line through (x, y)."""
    ax.add_patch(Arc((x - 0.18, y), 0.3, 0.5, theta1=-70, theta2=70, color=color, lw=1.5,
                     zorder=5))
    ax.add_patch(Arc((x + 0.18, y), 0.3, 0.5, theta1=110, theta2=250, color=color, lw=1.5,
                     zorder=5))


def label(ax, x, y, text, color="k", **kw):
    kw.setdefault("fontsize", 8)
    ax.text(x, y, text, color=color, zorder=7, **kw)


def draw(path: str | Path) -> None:
    fig, ax = plt.subplots(figsize=(13.5, 8.4))
    ax.set_xlim(-0.6, 16.6)
    ax.set_ylim(-0.6, 9.6)
    ax.set_aspect("equal")
    ax.axis("off")

    xp, xm, r = 2.2, 13.2, 0.8
    boxed = dict(fc="white", ec="none", pad=0.3)

    # ---- the two sides (lumped volumes) ------------------------------------------------
    line(ax, [(xp, 4.0 + r), (xp, Y1), (xm, Y1), (xm, 4.0 + r)], SIDE1, lw=3)
    line(ax, [(xp, 4.0 - r), (xp, Y2), (xm, Y2), (xm, 4.0 - r)], SIDE2, lw=3)
    label(ax, 5.0, Y1 + 0.2, "side 1:  volume V1 = line_volume,  pressure p1  "
          "(high in forward)", SIDE1, fontsize=10, fontweight="bold")
    label(ax, 5.0, Y2 - 0.45, "side 2:  volume V2 = line_volume,  pressure p2", SIDE2,
          fontsize=10, fontweight="bold")
    arrow(ax, (11.4, Y1), (12.0, Y1), SIDE1, lw=2, head=16)
    arrow(ax, (12.0, Y2), (11.4, Y2), SIDE2, lw=2, head=16)

    # ---- pump and motor ----------------------------------------------------------------
    machine(ax, xp, 4.0, r, True, "", ("B", "A"), variable=True)
    machine(ax, xm, 4.0, r, False, "", ("A", "B"), variable=False)
    label(ax, xp, 4.0, "pump\n9 pistons", ha="center", va="center", bbox=boxed)
    label(ax, xm, 4.0, "motor\n9 pistons", ha="center", va="center")
    # prime mover shaft
    line(ax, [(-0.3, 4.0), (xp - r, 4.0)], "k", lw=2.5)
    label(ax, -0.5, 4.25, "omega_p\n(input)", fontsize=8)
    # motor shaft, flywheel, friction, load
    line(ax, [(xm + r, 4.0), (xm + 2.6, 4.0)], "k", lw=2.5)
    ax.add_patch(Rectangle((xm + 1.3, 3.3), 0.35, 1.4, fc="#dddddd", ec="k", lw=1.4, zorder=4))
    label(ax, xm + 0.95, 4.85, "J: motor + flywheel", fontsize=8)
    label(ax, xm + 0.95, 5.3, "LuGre / Stribeck friction,\nload T_load + dyno", fontsize=7.5)
    ax.add_patch(FancyArrowPatch((xm + 2.75, 4.45), (xm + 2.75, 3.55), arrowstyle="-|>",
                                 mutation_scale=10, color="k", lw=1.2,
                                 connectionstyle="arc3,rad=-0.9", zorder=6))
    label(ax, xm + 2.4, 3.0, "omega_m", fontsize=8)
    # leakage to case (piston-bore gaps)
    for x in (xp - 0.55, xm + 0.55):
        line(ax, [(x, 4.0 - 0.6), (x, 2.35)], DRAIN, lw=1.2, ls="--")
        tank(ax, x, 2.35)
    label(ax, xp - 0.45, 1.75, "bore leakage to case", DRAIN, fontsize=7)
    label(ax, xm + 0.1, 1.75, "bore leakage to case", DRAIN, fontsize=7)

    # ---- charge circuit ----------------------------------------------------------------
    xcp = 4.0
    ax.add_patch(Circle((xcp, YC), 0.38, fill=False, lw=1.8, color="k", zorder=4))
    ax.add_patch(Polygon([(xcp - 0.1, YC + 0.26), (xcp + 0.1, YC + 0.26), (xcp, YC + 0.38)],
                         color="k", zorder=5))
    line(ax, [(xp + r, 4.0), (xcp - 0.38, YC)], "k", lw=1.5, ls=(0, (4, 2)))
    line(ax, [(xcp, YC - 0.38), (xcp, YC - 0.8)], DRAIN, lw=1.4)
    tank(ax, xcp, YC - 0.8)
    label(ax, xcp - 0.3, 2.7, "charge pump\n13.8 cc/rev\n(pump shaft)", fontsize=7.5,
          ha="right")
    yc = YC + 0.7
    line(ax, [(xcp, YC + 0.38), (xcp, yc), (7.0, yc)], CHARGE, lw=2)
    label(ax, 5.55, yc - 0.4, "charge node p_c", CHARGE, fontsize=8.5, fontweight="bold")
    # charge relief to case
    xr = 5.3
    dot(ax, xr, yc, CHARGE)
    line(ax, [(xr, yc), (xr, 2.4)], CHARGE, lw=1.6)
    relief(ax, xr, 3.3, up=False, color=CHARGE)
    tank(ax, xr, 2.4)
    label(ax, xr + 0.75, 2.95, "charge relief\n16 bar", fontsize=7.5)
    # check valves into each side
    xc = 7.0
    line(ax, [(xc, yc), (xc, Y1)], CHARGE, lw=1.6)
    line(ax, [(xc, yc), (xc, Y2)], CHARGE, lw=1.6)
    dot(ax, xc, yc, CHARGE)
    dot(ax, xc, Y1, SIDE1)
    dot(ax, xc, Y2, SIDE2)
    check_valve(ax, xc, 5.6, up=True, color="k")
    check_valve(ax, xc, 2.6, up=False, color="k")
    label(ax, xc + 0.3, 5.5, "check 1", fontsize=7.5)
    label(ax, xc + 0.3, 2.5, "check 2", fontsize=7.5)

    # ---- IPOR reliefs between the sides ------------------------------------------------
    for x, up, name in ((8.4, False, "IPOR 1\n320 bar\n1 -> 2"),
                        (9.6, True, "IPOR 2\n320 bar\n2 -> 1")):
        line(ax, [(x, Y1), (x, Y2)], "k", lw=1.6)
        dot(ax, x, Y1, SIDE1)
        dot(ax, x, Y2, SIDE2)
        relief(ax, x, 4.0, up=up, color="k")
        label(ax, x + 0.1, 2.15, name, fontsize=7, ha="left")

    # ---- shuttle / loop flushing -------------------------------------------------------
    xs = 10.8
    ax.add_patch(Rectangle((xs - 0.35, 3.3), 0.7, 1.4, fc="white", ec="k", lw=1.4, zorder=4))
    for k in (1, 2):
        ax.plot([xs - 0.35, xs + 0.35], [3.3 + 0.467 * k, 3.3 + 0.467 * k], color="k",
                lw=0.8, zorder=5)
    line(ax, [(xs, Y1), (xs, 4.7)], "k", lw=1.4)
    line(ax, [(xs, Y2), (xs, 3.3)], "k", lw=1.4)
    dot(ax, xs, Y1, SIDE1)
    dot(ax, xs, Y2, SIDE2)
    line(ax, [(xs + 0.35, 4.0), (xs + 0.75, 4.0), (xs + 0.75, 2.35)], DRAIN, lw=1.4)
    orifice_v(ax, xs + 0.75, 3.0, DRAIN)
    tank(ax, xs + 0.75, 2.35)
    label(ax, xs - 0.55, 4.85, "shuttle 10 bar", fontsize=7.5)
    label(ax, xs + 0.9, 2.9, "flushing\norifice:\nlow side\nto case", fontsize=7,
          color=DRAIN)

    # ---- swash control -----------------------------------------------------------------
    yv = 8.2
    ax.add_patch(Rectangle((0.1, yv - 0.35), 2.2, 0.7, fc="white", ec="k", lw=1.6, zorder=4))
    ax.add_patch(Rectangle((1.12, yv - 0.35), 0.16, 0.7, color="k", zorder=5))
    for x0, x1 in ((0.15, 1.1), (1.3, 2.25)):
        n = 8
        zx = [x0 + (x1 - x0) * k / n for k in range(n + 1)]
        zy = [yv + (0.15 if k % 2 else -0.15) for k in range(n + 1)]
        line(ax, list(zip(zx, zy)), "#777777", lw=0.9, z=5)
    label(ax, 1.4, 7.25, "servo piston x (eq 16-19),\nsprings K about x_null", fontsize=7.5)
    # linkage to the swash
    line(ax, [(1.2, yv - 0.35), (1.2, 5.3), (1.35, 4.65)], CONTROL, lw=1.3, ls=":")
    label(ax, -0.5, 5.7, "alpha = x / arm,\nswivel force\nM_x / arm", CONTROL, fontsize=7.5)
    # 4-way valve
    xv0 = 3.4
    for k in range(3):
        ax.add_patch(Rectangle((xv0 + 0.6 * k, yv - 0.3), 0.6, 0.6, fc="white", ec="k",
                               lw=1.3, zorder=4))
    for xb in (xv0 - 0.35, xv0 + 1.8):
        ax.add_patch(Rectangle((xb, yv - 0.2), 0.35, 0.4, fc="#eeeeee", ec="k", lw=1.0,
                               zorder=4))
    label(ax, xv0 - 0.55, yv - 0.6, "i_fwd", CONTROL, fontsize=8)
    label(ax, xv0 + 1.85, yv - 0.6, "i_rev", CONTROL, fontsize=8)
    label(ax, xv0 + 2.35, yv - 0.1, "4-way valve, spool y (eq 16 pressures);\n"
          "open centre: both servo chambers drain at y = 0", fontsize=7.5)
    # servo chamber lines S1, S2
    line(ax, [(xv0 + 0.75, yv + 0.3), (xv0 + 0.75, yv + 0.75), (0.5, yv + 0.75),
              (0.5, yv + 0.35)], CONTROL, lw=1.4)
    line(ax, [(xv0 + 1.05, yv + 0.3), (xv0 + 1.05, yv + 1.0), (1.9, yv + 1.0),
              (1.9, yv + 0.35)], CONTROL, lw=1.4)
    label(ax, 0.55, yv + 0.45, "p_s1", CONTROL, fontsize=7.5)
    label(ax, 1.95, yv + 0.45, "p_s2", CONTROL, fontsize=7.5)
    # supply from the charge node (hops over side 1) and drain to case
    xs_sup = xv0 + 0.75
    line(ax, [(xs_sup, yv - 0.3), (xs_sup, yc)], CHARGE, lw=1.4)
    hop(ax, xs_sup, Y1, CHARGE)
    dot(ax, xs_sup, yc, CHARGE)
    line(ax, [(xv0 + 1.05, yv - 0.3), (xv0 + 1.05, yv - 0.75)], DRAIN, lw=1.4)
    tank(ax, xv0 + 1.05, yv - 0.75)
    label(ax, xs_sup + 0.1, 5.2, "control\nflow", CHARGE, fontsize=7)

    # ---- case and legend ---------------------------------------------------------------
    tank(ax, xm + 1.7, 1.0)
    label(ax, xm + 2.15, 0.75, "case (fixed\npressure)", DRAIN, fontsize=8)
    label(ax, -0.5, -0.45,
          "Forward: alpha > 0, omega_p > 0: pump port B delivers into side 1, motor port A "
          "takes it, omega_m > 0.  Side 1 = pump B / motor A;  side 2 = pump A / motor B.",
          fontsize=8.5)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("circuit.png")
    draw(out)
    print(out)
