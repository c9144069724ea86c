"""`mapp import`: scenarios from db-CBS instances and ROS maps (common.importers)."""
from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from common.importers import ImportFormatError
from common.importers.toml_out import toml_text
from common.plans.plan import atomic_write_text
from common.world.scenario import ScenarioError, scenario_from_dict

from .arguments import finite

EXIT_OK, EXIT_USAGE = 0, 2


def add_import_parser(sub) -> None:
    imp = sub.add_parser("import", help="write a scenario from a db-CBS instance or a ROS map")
    kinds = imp.add_subparsers(dest="source", required=True, parser_class=type(imp))
    db = kinds.add_parser("dbcbs", help="a db-CBS instance (environment + robots YAML)")
    db.add_argument("file", help="the instance's YAML file")
    db.add_argument("--margin", type=finite, default=None, metavar="M",
                    help="safety radius = body radius + M metres (default 0.1, or less where "
                         "the instance's poses leave less room, down to 0.02; the output says)")
    ros = kinds.add_parser("rosmap", help="a nav2 map_server map (YAML + PGM) and a team")
    ros.add_argument("file", help="the map's YAML file")
    ros.add_argument("--robots", required=True, metavar="ROBOTS.toml",
                     help="[[robots]] (and [robot_defaults], [planner], name) in scenario format")
    ros.add_argument("--unknown", choices=["obstacle", "free"], default="obstacle",
                     help="what unknown cells are (default: obstacle)")
    ros.add_argument("--exact-thresholds", action="store_true",
                     help="classify shade 205 by the thresholds like map_server (which reads "
                          "map_saver's unknown cells as free at free_thresh 0.25)")
    ros.add_argument("--cells", choices=["reference", "inline", "polygons"], default="reference",
                     help="how the scenario holds the map: a reference to its YAML (default), "
                          "its cells copied in, or the blocked cells traced as polygons")
    for p in (db, ros):
        p.add_argument("-o", "--out", metavar="OUT.toml",
                       help="output scenario (default: the input's name with .toml, in the "
                            "current folder; an existing file is only replaced when named here)")


def cmd_import(args) -> int:
    from common.importers.dbcbs import import_dbcbs
    from common.importers.rosmap import import_rosmap
    source = Path(args.file)
    out = Path(args.out) if args.out else Path(source.stem + ".toml")
    if not args.out and out.exists():
        print(f"mapp import: {out} exists; name the output with -o to replace it", file=sys.stderr)
        return EXIT_USAGE
    try:
        if args.source == "dbcbs":
            margin = args.margin   # None: the default, or what the poses leave (the header says)
            if margin is not None and not margin >= 0:
                raise ImportFormatError("<command line>", "--margin", "must be >= 0")
            doc, header = import_dbcbs(source, margin=margin)
            blame = str(source)
        else:
            doc, header = import_rosmap(source, Path(args.robots), unknown=args.unknown,
                                        exact_thresholds=args.exact_thresholds,
                                        cells=args.cells, out_dir=out.parent)
            blame = f"{source} with {args.robots}"
        try:   # what the planner will read: the document (junk from the robots file is
            # refused by field here), then the written text, loaded as a scenario
            scenario_from_dict(doc, file=blame, base=out.parent)
            text = toml_text(doc, header)
            scenario = scenario_from_dict(tomllib.loads(text), file=blame, base=out.parent)
        except ScenarioError as exc:
            print(f"mapp import: the imported scenario is not plannable: {exc}", file=sys.stderr)
            for line in header[1:]:   # the assumptions that led there
                print(f"  {line}", file=sys.stderr)
            return EXIT_USAGE
    except ImportFormatError as exc:
        print(f"mapp import: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        atomic_write_text(out, text)
    except OSError as exc:
        print(f"mapp import: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    grid = (f", a map of {scenario.grid.shape[1]} x {scenario.grid.shape[0]} cells"
            if scenario.grid is not None else "")
    print(f"wrote {out}: {len(scenario.robots)} robots, {len(scenario.obstacles)} obstacles"
          f"{grid}, workspace {scenario.workspace.width:g} x {scenario.workspace.height:g} m")
    return EXIT_OK
