"""Figures of a run: paths with safety tubes (paper Fig. 1-2) and convergence (Fig. 5, 7)."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon as PolygonPatch  # noqa: E402
from shapely.geometry import LineString  # noqa: E402

from common.world.model import Scenario  # noqa: E402
from common.plans.validate import dense_curve  # noqa: E402


def robot_colours(n: int) -> list:
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(n)]


def _save(fig, path: Path) -> None:
    """Atomic: render to a temporary file in the same folder, then rename."""
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=130, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)


def draw_workspace(ax, scenario: Scenario, rho: float) -> None:
    ws = scenario.workspace
    ax.add_patch(plt.Rectangle((ws.xmin, ws.ymin), ws.width, ws.height, fill=False, lw=1.5,
                               color="black"))
    ax.add_patch(plt.Rectangle((ws.xmin + rho, ws.ymin + rho), ws.width - 2 * rho,
                               ws.height - 2 * rho, fill=False, lw=0.8, ls=":", color="grey"))
    from shapely.geometry import Polygon
    if scenario.grid is not None:
        draw_occupancy(ax, scenario, rho)
    for poly in scenario.obstacles:
        grown = Polygon(poly).buffer(rho)
        ax.add_patch(PolygonPatch(np.asarray(grown.exterior.coords), closed=True, fill=False,
                                  ls=":", lw=0.8, color="grey"))
        ax.add_patch(PolygonPatch(np.asarray(poly), closed=True, color="0.45"))
    ax.set_xlim(ws.xmin - 0.05, ws.xmax + 0.05)
    ax.set_ylim(ws.ymin - 0.05, ws.ymax + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


_CORNERS: dict = {}   # a map's corner distances, once per figure run (several panels)


def draw_occupancy(ax, scenario: Scenario, rho: float) -> None:
    """The map's cells as map_saver writes them and RViz shows them (free light, occupied
    black, unknown grey), and where the robots' centres may not go (dotted: rho from a
    blocked cell)."""
    from common.world.occupancy import FREE, OCCUPIED, corner_distances

    grid = scenario.grid
    shade = np.full(grid.shape, 205, dtype=np.uint8)
    shade[grid.cells == FREE] = 254
    shade[grid.cells == OCCUPIED] = 0
    x0, y0, x1, y1 = grid.extent
    ax.imshow(shade, cmap="gray", vmin=0, vmax=255, extent=(x0, x1, y0, y1),
              interpolation="nearest", zorder=0)
    corners = _CORNERS.get(grid)
    if corners is None:
        corners = _CORNERS[grid] = corner_distances(grid.blocked, grid.resolution)
    if np.isfinite(corners).any():
        xs = x0 + grid.resolution * np.arange(corners.shape[1])
        ys = y0 + grid.resolution * np.arange(corners.shape[0])
        ax.contour(xs, ys, corners, levels=[rho], colors="grey", linewidths=0.6,
                   linestyles=":", zorder=1)


def _pose_arrow(ax) -> float:
    """The length of a pose's heading arrow: 9 cm, longer in a large workspace."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    return max(0.09, 0.02 * max(x1 - x0, y1 - y0))


def draw_pose(ax, pose, colour, marker) -> None:
    x, y, h = pose
    length = _pose_arrow(ax)
    ax.plot(x, y, marker, color=colour, ms=7, mec="black", mew=0.6, zorder=5)
    ax.arrow(x, y, length * np.cos(h), length * np.sin(h), width=length * 0.09, color=colour,
             length_includes_head=True, zorder=6)


def draw_failures(ax, failures: list[dict], scenario: Scenario) -> None:
    """Red crosses where a robot misses a wall/obstacle clearance or its curvature bound (or
    its pose), red circles where two robots come too close (of the separation they need)."""
    rho = {r.id: r.safety_radius for r in scenario.robots}
    crossed = circled = False
    for f in failures:
        if f.get("x") is None:
            continue
        if f["constraint"] == "separation":
            need = sum(rho.get(r, 0.0) for r in f["robots"])
            ax.add_patch(plt.Circle((f["x"], f["y"]), need / 2, fill=False, color="red",
                                    lw=1.6, zorder=8,
                                    label=None if circled else "robots too close"))
            circled = True
        else:
            ax.plot(f["x"], f["y"], "x", color="red", ms=11, mew=2.2, zorder=8,
                    label=None if crossed else "constraint fails")
            crossed = True
        ax.annotate(f"{'-'.join(f['robots'])} {f['constraint']}", (f["x"], f["y"]),
                    xytext=(5, 5), textcoords="offset points", color="red", fontsize=7,
                    zorder=9)


def draw_turns(ax, robot, entry: dict, colour) -> None:
    """Where a robot turns on the spot (a plan entry's turn motions): a ring around the pose
    and the angle, in degrees, beside it."""
    motions = entry.get("motions") or ()
    for k, m in enumerate(motions):
        if m.get("kind") != "turn":
            continue
        at_start = k == 0
        x, y = (robot.start if at_start else robot.goal)[:2]
        ax.add_patch(plt.Circle((x, y), 1.6 * robot.radius, fill=False, color=colour, lw=1.2,
                                ls=(0, (2, 1))))
        ax.annotate(f"turns {np.degrees(float(m['angle'])):+.0f} deg", (x, y),
                    xytext=(6, 6 if at_start else -10), textcoords="offset points",
                    fontsize=7, color=colour)


def plot_paths(plan: dict, scenario: Scenario, path: Path, title: str | None = None,
               failures: list[dict] | None = None) -> None:
    ws = scenario.workspace
    fig, ax = plt.subplots(figsize=(9, float(np.clip(7.5 * ws.height / ws.width, 4.0, 14.0))))
    rho = max(r.safety_radius for r in scenario.robots)
    draw_workspace(ax, scenario, rho)
    entries = {r["id"]: r for r in plan["robots"]}
    for robot, colour in zip(scenario.robots, robot_colours(len(scenario.robots))):
        entry = entries.get(robot.id)
        if entry is None:
            continue
        pts = dense_curve(robot, entry, n=1500).points
        # Simplified to 1 mm first: buffering the dense polyline costs seconds per robot.
        tube = LineString(pts).simplify(0.001).buffer(robot.safety_radius, quad_segs=8)
        for geom in getattr(tube, "geoms", [tube]):
            ax.add_patch(PolygonPatch(np.asarray(geom.exterior.coords), closed=True,
                                      color=colour, alpha=0.15, lw=0))
        reverse = any(m.get("direction") == "reverse" for m in entry.get("motions") or ())
        ax.plot(pts[:, 0], pts[:, 1], ":" if reverse else "--", color=colour, lw=1.6,
                label=f"{robot.id}  v={entry['speed']:.3f} m/s  L={entry['length']:.2f} m"
                      + ("  (reverse)" if reverse else ""))
        draw_pose(ax, robot.start, colour, "o")
        draw_pose(ax, robot.goal, colour, "s")
        draw_turns(ax, robot, entry, colour)
    if failures:
        draw_failures(ax, failures, scenario)
    status = "feasible" if plan.get("feasible") else "NOT feasible"
    if plan.get("method") == "sequential":
        replanned = (plan.get("sequential") or {}).get("replanned") or []
        who = ", ".join(replanned) if len(replanned) < len(plan["robots"]) else "every robot"
        status += f"\n(fallback: {who} one at a time, on the certificate's witness)"
    ax.set_title(title or f"{scenario.name}: paths with safety tubes (rho = {rho:g} m), {status}")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    _save(fig, path)


def plot_convergence(history: list[dict], path: Path, title: str = "") -> None:
    epochs = [h["epoch"] for h in history]
    cost = [h["cost"] for h in history]
    viol = np.array([h["violation"] for h in history], dtype=float)
    fig, ax1 = plt.subplots(figsize=(8, 4.5))
    ax1.plot(epochs, cost, "o-", color="tab:blue", label="total cost")
    ax1.set_xlabel("epoch")
    ax1.set_ylabel("total cost  (sum of T_i + (v_i - v_pref)^2)", color="tab:blue")
    ax2 = ax1.twinx()
    positive = viol > 0
    # A log axis has no 0: feasible epochs sit on a floor two decades below the smallest
    # positive violation, and that tick is labelled 0.
    floor = viol[positive].min() / 100 if positive.any() else 1e-6
    shown = np.where(positive, viol, floor)
    ax2.semilogy(epochs, shown, "--", color="tab:red", lw=1)
    ax2.semilogy(np.array(epochs)[positive], viol[positive], "s", color="tab:red",
                 label="total violation")
    ax2.semilogy(np.array(epochs)[~positive], shown[~positive], "s", mfc="white",
                 color="tab:red", label="violation 0 (feasible)")
    ax2.set_ylim(floor / 2, max(viol.max(), floor) * 3)
    ticks = [floor] + [10.0 ** e for e in range(int(np.ceil(np.log10(floor * 3))),
                                                 int(np.floor(np.log10(max(viol.max(), floor)))) + 1)]
    ax2.set_yticks(ticks, ["0"] + [f"1e{int(np.log10(t))}" for t in ticks[1:]])
    ax2.minorticks_off()
    ax2.set_ylabel("total constraint violation (log scale)", color="tab:red")
    ax2.legend(loc="upper right", fontsize=8)
    ax1.xaxis.get_major_locator().set_params(integer=True)
    first = next((h["epoch"] for h in history if h["violation"] == 0), None)
    if first is not None:
        ax1.axvline(first, color="green", ls=":", lw=1)
        ax1.text(first, max(cost), f" feasible from epoch {first}", color="green", va="top")
    ax1.set_title(title or "Convergence of the complete solution")
    ax1.grid(alpha=0.3)
    _save(fig, path)
