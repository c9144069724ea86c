"""Figures of a tracked execution: execution.png (the robots at a few instants, the shared
clock below) and execution.gif."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from common.world.model import Scenario
from common.plans.validate import dense_curve

from .execution_report import held_share
from .figures import _save, draw_workspace, plt, robot_colours


def write_execution_figure(execution, plan: dict, scenario: Scenario, path: Path,
                           instants: int = 4) -> None:
    """Executed against planned paths, with robots drawn at a few instants (paper Fig. 1), and
    below them the shared clock: plan time s(t) against time, flat where robots waited."""
    times = execution.times
    picks = np.linspace(0, len(times) - 1, instants + 2)[1:-1].astype(int)
    fig = plt.figure(figsize=(4.2 * instants, 5.6))
    grid = fig.add_gridspec(2, instants, height_ratios=[3.3, 1.6], hspace=0.35)
    axes = [fig.add_subplot(grid[0, c]) for c in range(instants)]
    colours = robot_colours(execution.n)
    rho = max(r.safety_radius for r in scenario.robots)
    entries = {r["id"]: r for r in plan["robots"]}
    for ax, k in zip(axes, picks):
        draw_workspace(ax, scenario, rho)
        for i, (robot, colour) in enumerate(zip(scenario.robots, colours)):
            planned = dense_curve(robot, entries[robot.id], n=800).points
            ax.plot(planned[:, 0], planned[:, 1], "--", color=colour, lw=0.9)
            done = execution.poses[i, : k + 1]
            ax.plot(done[:, 0], done[:, 1], "-", color=colour, lw=1.6)
            x, y, psi = execution.poses[i, k]
            ax.add_patch(plt.Circle((x, y), robot.safety_radius, color=colour, alpha=0.18))
            ax.add_patch(plt.Circle((x, y), robot.radius, color=colour, alpha=0.9))
            ax.plot([x, x + robot.radius * np.cos(psi)], [y, y + robot.radius * np.sin(psi)],
                    color="black", lw=1)
        ax.set_title(f"t = {times[k]:.1f} s, s = {execution.plan_time[:, k].min():.1f} s",
                     fontsize=9)
        ax.set_xlabel("")
        ax.set_ylabel("")
    clock_ax = fig.add_subplot(grid[1, :])
    for i, colour in enumerate(colours):
        clock_ax.plot(times, times - execution.plan_time[i], "-", color=colour, lw=1.2,
                      label=execution.names[i] if execution.n <= 8 else None)
    delay = times - execution.plan_time.min(axis=0)
    title = (f"shared clock: t - s(t), how far each tracker's plan time is behind time (rising "
             f"where robots waited for the most delayed one); {delay[-1]:.2f} s at the end; "
             f"moving robots held {100 * held_share(execution):.0f} % of their steps")
    if execution.fault is not None:
        clock_ax.axvline(execution.fault["t"], color="red", lw=1.2,
                         label=f"stop: {execution.fault.get('robot') or 'all'}")
        title += f"; STOPPED at t = {execution.fault['t']:.2f} s"
    clock_ax.set_xlabel("t (s)")
    clock_ax.set_ylabel("t - s (s)")
    clock_ax.set_title(title, fontsize=9)
    clock_ax.legend(fontsize=7, ncol=5, loc="upper left", frameon=False)
    fig.suptitle(f"{scenario.name}: executed (solid) vs planned (dashed); disks: body and "
                 f"safety radius; min separation {execution.min_separation:.3f} m")
    _save(fig, path)


def write_execution_gif(execution, plan: dict, scenario: Scenario, path: Path,
                        frames: int = 60) -> None:
    from matplotlib.animation import FuncAnimation, PillowWriter
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    rho = max(r.safety_radius for r in scenario.robots)
    draw_workspace(ax, scenario, rho)
    colours = robot_colours(execution.n)
    entries = {r["id"]: r for r in plan["robots"]}
    bodies = []
    for robot, colour in zip(scenario.robots, colours):
        planned = dense_curve(robot, entries[robot.id], n=800).points
        ax.plot(planned[:, 0], planned[:, 1], "--", color=colour, lw=0.8)
        bodies.append(ax.add_patch(plt.Circle((0, 0), robot.safety_radius, color=colour,
                                              alpha=0.5)))
    title = ax.set_title("")
    picks = np.linspace(0, len(execution.times) - 1, frames).astype(int)

    def draw(f):
        k = picks[f]
        for i, body in enumerate(bodies):
            body.center = tuple(execution.poses[i, k, :2])
        title.set_text(f"{scenario.name}  t = {execution.times[k]:.1f} s  plan time "
                       f"s = {execution.plan_time[:, k].min():.1f} s")
        return bodies + [title]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    tmp = path.with_name(f".{path.name}.tmp.gif")
    anim.save(tmp, writer=PillowWriter(fps=12))
    plt.close(fig)
    tmp.replace(path)
