"""Paths of a robot that drives circles of one radius R about a chain of centres, joined by
their common tangents (the outer one keeps the rotation, the inner one reverses it), and their
exact form as a rational quadratic NURBS (arcs and segments): the geometry of the fallback plan
(common.planner.fallback.sequential_plan)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_ARC = 1e-5      # m: a shorter arc is left out of the curve (nurbs)


@dataclass
class Arc:
    centre: np.ndarray
    rotation: int       # +1 counter-clockwise (a left circle), -1 clockwise
    heading: float      # the robot's heading where the arc begins
    sweep: float        # >= 0: how far it turns


@dataclass
class Line:
    a: np.ndarray
    b: np.ndarray


def left_of(theta: float) -> np.ndarray:
    return np.array([-math.sin(theta), math.cos(theta)])


def direction(theta: float) -> np.ndarray:
    return np.array([math.cos(theta), math.sin(theta)])


def on_circle(centre, rotation: int, radius: float, heading: float) -> np.ndarray:
    """Where a robot driving the circle about `centre` is when it heads `heading`."""
    return centre - rotation * radius * left_of(heading)


def tangent(ca, ra: int, cb, rb: int, radius: float) -> tuple[float, float] | None:
    """(heading, length) of the common tangent from the circle about ca (rotation ra) to the
    one about cb (rotation rb); None if there is none (inner tangent, centres < 2R apart)."""
    d = cb - ca
    dist = float(np.hypot(*d))
    phi = math.atan2(d[1], d[0])
    if ra == rb:
        return phi, dist
    if dist < 2 * radius + 1e-9:
        return None
    return phi + math.asin(2 * ra * radius / dist), math.sqrt(dist * dist - 4 * radius * radius)


def sweep_between(rotation: int, heading_in: float, heading_out: float) -> float:
    """How far a circle of `rotation` turns from one heading to the other, in [0, 2 pi)
    (a difference rounded to just below 0 is no turn, not a whole one)."""
    sweep = (rotation * (heading_out - heading_in)) % (2 * math.pi)
    return 0.0 if sweep > 2 * math.pi - 1e-9 else sweep


def rotations(centres, radius: float, first: int, last: int, h_in: float, h_out: float
               ) -> list[int] | None:
    """The rotations about the centres (first and last given) that make the path shortest:
    a dynamic programme over consecutive pairs of rotations."""
    n = len(centres)
    if n == 1:
        return [first] if first == last else None
    sides = (1, -1)
    tangents = [{(a, b): tangent(centres[i], a, centres[i + 1], b, radius)
                 for a in sides for b in sides} for i in range(n - 1)]

    def allowed(i, s):
        return (i > 0 or s == first) and (i < n - 1 or s == last)

    # best[(a, b)] for edge i: the shortest path up to the end of tangent i
    best: dict = {}
    for a in sides:
        for b in sides:
            tg = tangents[0][(a, b)]
            if tg is not None and allowed(0, a) and allowed(1, b):
                best[(a, b)] = (radius * sweep_between(a, h_in, tg[0]) + tg[1], [a, b])
    for i in range(1, n - 1):
        nxt: dict = {}
        for (a, b), (cost, rots) in best.items():
            heading = tangents[i - 1][(a, b)][0]
            for c in sides:
                tg = tangents[i][(b, c)]
                if tg is None or not allowed(i + 1, c):
                    continue
                total = cost + radius * sweep_between(b, heading, tg[0]) + tg[1]
                if (b, c) not in nxt or total < nxt[(b, c)][0]:
                    nxt[(b, c)] = (total, rots + [c])
        best = nxt
    finals = [(cost + radius * sweep_between(b, tangents[-1][(a, b)][0], h_out), rots)
              for (a, b), (cost, rots) in best.items()]
    return min(finals, key=lambda f: f[0])[1] if finals else None


def robot_pieces(centres, rotations, radius: float, h_in: float, h_out: float):
    """Arcs about every centre joined by tangents: a list of (vertex index, arc, line|None)."""
    out = []
    heading = h_in
    for i, c in enumerate(centres):
        if i + 1 < len(centres):
            th, _ = tangent(c, rotations[i], centres[i + 1], rotations[i + 1], radius)
        else:
            th = h_out
        sweep = sweep_between(rotations[i], heading, th)
        if len(centres) == 1 and sweep < 1e-9:
            sweep = 2 * math.pi         # a goal on the start: one turn of its circle
        arc = Arc(np.asarray(c, float), rotations[i], heading, sweep)
        line = None
        if i + 1 < len(centres):
            a = on_circle(c, rotations[i], radius, th)
            b = on_circle(centres[i + 1], rotations[i + 1], radius, th)
            line = Line(a, b)
        out.append((i, arc, line))
        heading = th
    return out


def nurbs(segs, radius: float, turns: dict[int, int]):
    """Control points, weights, knots and length of the arcs and lines, as a degree-2
    rational curve with a double knot between pieces (exact circles and segments). An arc
    shorter than MIN_ARC is left out (its curvature would be rounding noise): the line after
    it starts where it began, or the line before it, at the curve's end, ends where it ended."""
    beziers: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, float]] = []
    here = None        # where the curve is so far
    for idx, arc, line in segs:
        sweep = arc.sweep + 2 * math.pi * turns.get(idx, 0)
        start = on_circle(arc.centre, arc.rotation, radius, arc.heading)
        end = on_circle(arc.centre, arc.rotation, radius, arc.heading + arc.rotation * sweep)
        here = start if here is None else here
        # (at the curve's end a short arc stays unless a line before it can take its place)
        ends_on_line = line is None and bool(beziers) and beziers[-1][3] == 1.0  # a line's
        if radius * sweep >= MIN_ARC or (line is None and not ends_on_line and sweep > 1e-9):
            parts = max(1, int(math.ceil(sweep / (math.pi / 2) - 1e-9)))
            step = sweep / parts
            h = arc.heading
            for _ in range(parts):
                h2 = h + arc.rotation * step
                p0 = on_circle(arc.centre, arc.rotation, radius, h)
                p2 = on_circle(arc.centre, arc.rotation, radius, h2)
                p1 = p0 + radius * math.tan(step / 2) * direction(h)
                beziers.append((p0, p1, p2, math.cos(step / 2), radius * step))
                h = h2
            here = beziers[-1][2]
        elif ends_on_line and radius * sweep > 0.0:
            here = beziers.pop()[0]           # the last line, to the curve's end instead
            line = Line(here, end)
        if line is not None:
            seg = float(np.hypot(*(line.b - here)))
            if seg > 1e-9:
                beziers.append((here, 0.5 * (here + line.b), line.b, 1.0, seg))
                here = line.b
    ctrl = [beziers[0][0]]
    wts = [1.0]
    for p0, p1, p2, w1, _ in beziers:
        ctrl += [p1, p2]
        wts += [w1, 1.0]
    lengths = np.array([b[4] for b in beziers])
    total = float(lengths.sum())
    cuts = np.cumsum(lengths)[:-1] / total
    knots = [0.0, 0.0, 0.0] + [float(c) for c in cuts for _ in range(2)] + [1.0, 1.0, 1.0]
    return [[float(x), float(y)] for x, y in ctrl], wts, knots, total
