"""The generality families: scenarios unlike the paper's five, each certified solvable.

    python -m benchmarks.generality [--quick] [--out DIR]    # write the TOML files + manifest

Families (instance k of family F is drawn from numpy's default_rng([FAMILY_SEED[F], k, attempt]);
a held-out set K >= 1, `--set K`, draws from default_rng([FAMILY_SEED[F], k, attempt, K]) with the
same recipes, so its instances are new ones of the same families; `--run` plans and judges them):

* swap-line: 2-8 robots on a line, each driving to the mirrored place of the line (odd teams: a
  cyclic shift), headings towards the goal +-0.3 rad, in an empty room;
* swap-circle: 2-8 robots on a circle, each to the antipode, facing the centre +-0.2 rad;
* corridor: a 5-8 m corridor a little wider than a turning disk, with alcoves or a passing bay,
  2-4 robots at its ends, swapping ends or driving in a row;
* boxes: axis-aligned boxes covering 5-15 % of arenas from 3 x 2 m to 20 x 20 m, 2-16 robots,
  random poses and headings;
* convex: up to 8 random convex polygons in the paper's 3.2 x 2 m arena, the paper's robots, 2-6
  robots, random poses and headings;
* near-walls: every start and goal within a few centimetres to a few decimetres of a wall or an
  obstacle, random headings.

Robot models run from the paper's (rho 0.1075 m, omega_max 0.8 rad/s, v 0.05-0.1 m/s) to large,
slow-turning ones (rho 0.4 m, omega_max 0.5 rad/s, v 0.1-0.5 m/s); some teams mix models.

Every instance passes `common.world.scenario.scenario_from_dict` and `common.planner.fallback.certificate.certify`
(a constructive proof that it is solvable under the planner's model); a draw that fails either
is thrown away and drawn again from the next attempt number, so the files are a fixed function
of the seeds.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from common.world.scenario import ScenarioError, scenario_from_dict

from common.planner.fallback.certificate import certify, turning_radius
from .generality_families import DRAW, MODELS, to_toml

__all__ = ["MODELS", "FAMILIES", "Instance", "instances", "draw", "NoCertifiedDraw", "to_toml",
           "write_instances", "gallery", "main"]

MAX_ATTEMPTS = 200
FAMILIES = ("swap-line", "swap-circle", "corridor", "boxes", "convex", "near-walls")
FAMILY_SEED = {name: 1000 + 100 * k for k, name in enumerate(FAMILIES)}


@dataclass(frozen=True)
class Instance:
    """One instance's recipe: the family's draw function and its fixed parameters."""
    family: str
    index: int
    params: dict
    draw_set: int = 0      # 0: the repository's instances; K >= 1: held-out set K

    @property
    def name(self) -> str:
        suffix = f"-set{self.draw_set}" if self.draw_set else ""
        return f"{self.family}-{self.index:02d}{suffix}"

    def seed(self, attempt: int) -> list[int]:
        base = [FAMILY_SEED[self.family], self.index, attempt]
        return base + [self.draw_set] if self.draw_set else base


def _p(family: str, rows: list[dict]) -> list[Instance]:
    return [Instance(family, k, params) for k, params in enumerate(rows)]


def instances(quick: bool = False) -> list[Instance]:
    """Every instance of every family (quick: the first two of each, the smaller ones)."""
    full = [
        *_p("swap-line", [{"n": 2, "model": "large"}, {"n": 3, "model": "paper"},
                          {"n": 4, "model": "paper"}, {"n": 4, "model": "large"},
                          {"n": 6, "model": "medium"}, {"n": 8, "model": "paper"}]),
        *_p("swap-circle", [{"n": 2, "model": "paper"}, {"n": 4, "model": "large"},
                            {"n": 3, "model": "medium"}, {"n": 6, "model": "paper"},
                            {"n": 8, "model": "paper"}, {"n": 8, "model": "large"}]),
        *_p("corridor", [{"n": 2, "model": "paper", "layout": "alcoves", "traffic": "swap"},
                         {"n": 2, "model": "large", "layout": "alcoves", "traffic": "row"},
                         {"n": 2, "model": "large", "layout": "alcoves", "traffic": "swap"},
                         {"n": 2, "model": "medium", "layout": "bay", "traffic": "swap"},
                         {"n": 3, "model": "paper", "layout": "bay", "traffic": "row"},
                         {"n": 3, "model": "paper", "layout": "alcoves", "traffic": "swap"}]),
        *_p("boxes", [{"n": 2, "model": "paper", "width": 3.0, "height": 2.0, "density": 0.05},
                      {"n": 4, "model": "large", "width": 10.0, "height": 10.0,
                       "density": 0.10},
                      {"n": 4, "model": "paper", "width": 5.0, "height": 4.0, "density": 0.15},
                      {"n": 8, "model": "large", "width": 10.0, "height": 10.0,
                       "density": 0.10},
                      {"n": 8, "model": "mixed", "width": 8.0, "height": 6.0, "density": 0.08},
                      {"n": 16, "model": "medium", "width": 20.0, "height": 20.0,
                       "density": 0.12},
                      {"n": 16, "model": "paper", "width": 6.4, "height": 4.0,
                       "density": 0.05}]),
        *_p("convex", [{"n": 3, "count": 4}, {"n": 4, "count": 8}, {"n": 2, "count": 6},
                       {"n": 5, "count": 6}, {"n": 6, "count": 8}, {"n": 6, "count": 3}]),
        *_p("near-walls", [{"n": 2, "model": "paper", "width": 3.2, "height": 2.0, "count": 2},
                           {"n": 3, "model": "large", "width": 8.0, "height": 6.0,
                            "count": 3},
                           {"n": 4, "model": "mixed", "width": 5.0, "height": 4.0,
                            "count": 4},
                           {"n": 6, "model": "paper", "width": 4.0, "height": 3.0,
                            "count": 3},
                           {"n": 4, "model": "medium", "width": 6.0, "height": 6.0,
                            "count": 5}]),
    ]
    if not quick:
        return full
    return [i for i in full if i.index < 2]


class NoCertifiedDraw(RuntimeError):
    """No attempt of an instance's recipe drew a scenario the certificate accepts."""


def draw(inst: Instance) -> tuple[dict, dict]:
    """The scenario document of an instance and its record (attempts, certificate)."""
    reasons: dict[str, int] = {}
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(inst.seed(attempt))
        doc = DRAW[inst.family](rng, **inst.params)
        if not doc:
            reasons["poses could not be placed"] = reasons.get("poses could not be placed", 0) + 1
            continue
        doc = {"name": inst.name, **doc}
        try:
            scenario = scenario_from_dict(doc, file=f"<{inst.name}>")
        except ScenarioError as exc:
            reasons[exc.reason[:60]] = reasons.get(exc.reason[:60], 0) + 1
            continue
        cert = certify(scenario)
        if not cert.ok:
            key = cert.reason.split(": ", 1)[-1][:60]
            reasons[key] = reasons.get(key, 0) + 1
            continue
        record = {"name": inst.name, "family": inst.family, "index": inst.index,
                  "params": inst.params, "seed": inst.seed(attempt), "set": inst.draw_set,
                  "attempts": attempt + 1, "rejected": reasons,
                  "robots": len(scenario.robots), "obstacles": len(scenario.obstacles),
                  "arena_m": [scenario.workspace.width, scenario.workspace.height],
                  "turning_radius_m": max(turning_radius(r) for r in scenario.robots),
                  "certificate": cert.summary(), "witness": cert.moves, "scenario": doc}
        return doc, record
    top = sorted(reasons.items(), key=lambda kv: -kv[1])[:3]
    raise NoCertifiedDraw(f"{inst.name}: no certified draw in {MAX_ATTEMPTS} attempts "
                          f"(most rejections: {dict(top)})")


def write_instances(folder: Path, quick: bool = False, log=None, draw_set: int = 0) -> list[dict]:
    """Draw every instance, write FOLDER/NAME.toml and FOLDER/manifest.json; the records."""
    folder.mkdir(parents=True, exist_ok=True)
    records = []
    for inst in instances(quick):
        inst = replace(inst, draw_set=draw_set)
        try:
            doc, record = draw(inst)
        except NoCertifiedDraw as exc:
            if draw_set == 0:      # the repository's instances are all drawn, always
                raise
            # a held-out set may hold a recipe no attempt certifies (eight large robots whose
            # turning circles keep overlapping): left out and said, not the whole set lost
            if log:
                log(f"{inst.name}: left out: {exc}")
            continue
        header = (f"Generated by benchmarks.generality ({inst.family}, instance {inst.index}, "
                  f"seed {record['seed']}).\n{record['certificate']}.")
        path = folder / f"{inst.name}.toml"
        path.write_text(to_toml(doc, header))
        record["file"] = str(path)
        records.append(record)
        if log:
            log(f"{inst.name}: {record['robots']} robots, {record['obstacles']} obstacles, "
                f"{record['arena_m'][0]:g} x {record['arena_m'][1]:g} m, attempt "
                f"{record['attempts']}, {record['certificate']}")
    (folder / "manifest.json").write_text(json.dumps(records, indent=1) + "\n")
    return records


def gallery(records: list[dict], path: Path, solved: dict[str, bool] | None = None) -> Path:
    """One panel per instance: walls, obstacles, starts (circles) and goals (squares) with
    their headings and safety radii; titled with the verdict of a run when `solved` has one."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from coordinator.figures import draw_pose, draw_workspace, robot_colours

    cols = 6
    rows = max(1, math.ceil(len(records) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 2.7 * rows), squeeze=False)
    for ax, rec in zip(axes.flat, records):
        sc = scenario_from_dict(rec["scenario"], file=rec["name"])
        draw_workspace(ax, sc, max(r.safety_radius for r in sc.robots))
        for r, colour in zip(sc.robots, robot_colours(len(sc.robots))):
            for pose, marker in ((r.start, "o"), (r.goal, "s")):
                draw_pose(ax, pose, colour, marker)
                ax.add_patch(plt.Circle(pose[:2], r.safety_radius, fill=False, color=colour,
                                        lw=0.8))
        verdict = "" if not solved or rec["name"] not in solved else (
            ": solved" if solved[rec["name"]] else ": not solved")
        ax.set_title(f"{rec['name']}{verdict}", fontsize=8,
                     color="black" if not verdict or solved[rec["name"]] else "red")
        ax.tick_params(labelsize=6)
        ax.set_xlabel("")
        ax.set_ylabel("")
    for ax in axes.flat[len(records):]:
        ax.axis("off")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.generality",
                                description="write the generality instances as TOML files")
    p.add_argument("--quick", action="store_true", help="the first two instances of each family")
    p.add_argument("--set", type=int, default=0, dest="draw_set",
                   help="0: the repository's instances; K >= 1: held-out set K (new draws)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder of the files (default out/generality/scenarios[-setK])")
    p.add_argument("--run", action="store_true",
                   help="also plan every instance at the default settings and judge it with "
                        "`mapp validate`, two at a time; prints the per-family success")
    args = p.parse_args(argv)
    if args.draw_set < 0:
        p.error("--set must be >= 0")
    out = args.out or Path("out/generality/scenarios" +
                           (f"-set{args.draw_set}" if args.draw_set else ""))
    records = write_instances(out, args.quick, log=lambda s: print(s, file=sys.stderr),
                              draw_set=args.draw_set)
    print(f"wrote {out}/*.toml and {out}/manifest.json")
    if args.run:
        from .suites import BenchConfig, generality_rows, generality_summary
        cfg = BenchConfig(workdir=out.parent / (out.name + "-runs"),
                          log=lambda s: print(s, file=sys.stderr, flush=True))
        rows = generality_rows(cfg, records)
        (out / "results.json").write_text(json.dumps(rows, indent=1) + "\n")
        for family, fam in generality_summary(rows).items():
            print(f"{family}: solved {fam['solved']}/{fam['instances']} "
                  f"({100 * fam['rate']:.0f} %), median CPU {fam['cpu_s']['median']:.1f} s")
        solved = sum(r["solved"] for r in rows)
        print(f"solved {solved} of {len(rows)}; rows in {out}/results.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
