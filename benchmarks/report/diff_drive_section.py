"""The diff-drive section of docs/benchmarks.md: robots that turn on the spot (and some
reverse) in tight spots (benchmarks/diff_drive_family.py), per layout and per instance."""
from __future__ import annotations

from .markdown import gap, med, num, table, yes
from .planning_sections import GAP_WORDS, failure_words


def _why(row: dict) -> str:
    """A failed instance's reasons: its report.json's (dense check, fallback), else the exit
    code or `mapp validate`'s first violations."""
    if row["solved"]:
        return ""
    words = "; ".join(row.get("reasons") or []) or failure_words(row)
    return words.replace("|", "/")


LAYOUT_HEADER = ["layout", "robots", "solved", "rate", "by co-evolution", "wall s", "CPU s",
                 "arrival / bound: median / p90 / worst",
                 "start turns / goal turns / reverse", "redraws"]


def _layout_rows(g: dict) -> list[list]:
    redraws = {}
    for rec in g["manifest"]:
        redraws[rec["family"]] = redraws.get(rec["family"], 0) + rec["attempts"] - 1
    return [[name, ", ".join(str(n) for n in v["robots"]),
             f"{v['solved']}/{v['instances']}", f"{100 * v['rate']:.0f} %",
             v["by_coevolution"], med(v["wall_s"]), med(v["cpu_s"]),
             gap(v.get("arrival_over_bound")),
             f"{v['start_turns']} / {v['goal_turns']} / {v['reverse_drives']} of "
             f"{v['robots_total']}", redraws.get(name, 0)]
            for name, v in g["summary"].items()]


def _merged(results: dict) -> str:
    """The same instances measured on another tree (results key `diff_drive_merged`, its
    meta `note` saying which), per layout."""
    g = results.get("diff_drive_merged")
    if not g:
        return ""
    meta = g.get("meta") or {}
    total = sum(v["instances"] for v in g["summary"].values())
    solved = sum(v["solved"] for v in g["summary"].values())
    failed = [f"{r['name']} ({_why(r)})" for r in g["rows"] if not r["solved"]]
    return (f"\n\nThe same instances measured {meta.get('date', '?')} at commit "
            f"{meta.get('commit', '?')}: {meta.get('note', '')}; "
            f"{meta['duration_s'] / 60:.1f} min in all: {solved}/{total} solved"
            + (f"; not solved: {', '.join(failed)}" if failed else "") + ".\n\n"
            + table(LAYOUT_HEADER, _layout_rows(g)))


def diff_drive_section(results: dict) -> str:
    g = results.get("diff_drive")
    if not g:
        return "_not measured yet (`python -m benchmarks --only diff_drive`)_"
    meta = g.get("meta") or {}
    commit = meta.get("commit") or (results.get("machine") or {}).get("commit", "?")
    manifest = {r["name"]: r for r in g["manifest"]}
    rows = [[r["name"], r["robots"], yes(r["solved"]).strip("*"),
             r["method"] if r["solved"] else "-",
             r["epochs_to_feasible"] if r["epochs_to_feasible"] is not None else "-",
             num(r.get("arrival_over_bound"), 4), num(r["wall_s"]),
             "{start_turns} / {goal_turns} / {reverse_drives}".format(**r["motions"]),
             manifest[r["name"]]["attempts"], _why(r)]
            for r in g["rows"]]
    total = sum(v["instances"] for v in g["summary"].values())
    solved = sum(v["solved"] for v in g["summary"].values())
    cpu = f" on {meta['cpu']}" if meta.get("cpu") else ""
    load = f", load average {meta.get('load_before')} before" if meta.get("load_before") else ""
    duration = f", {meta['duration_s'] / 60:.1f} min in all" if meta.get("duration_s") else ""
    return (f"Measured {meta.get('date', '?')} at commit {commit}{cpu}{load}{duration}: "
            f"{solved}/{total} solved. `python -m benchmarks --only diff_drive` (`--quick`: the "
            "first instance of each layout; the files alone: `python -m "
            "benchmarks.diff_drive_family --out DIR`). Robots of `model = \"diff-drive\"`, "
            "about half with `reverse = true`: TurtleBot3-like (radius 0.105 m, rho 0.17 m, "
            "v 0.1-0.22 m/s, omega_max 2.84 rad/s, backwards at most 0.15 m/s) and the paper's "
            "robot. Layouts: *facing-walls* (starts facing a wall or box 2-5 cm beyond rho, "
            "their goal along that wall), *alcoves* (parked in dead-end niches facing inwards), "
            "*corridor-swap* (a corridor with one passing bay, robots facing their own end), "
            "*window* (a wall with one gap a little wider than a turning disk). Every instance "
            "is certified solvable: `certify` accepts its planning scenario (the forward "
            "unicycles the search plans, on the headings the problem definition chose); a draw "
            "that fails is drawn again (*redraws*). The certificate needs a free turning circle "
            "at every planning pose, so a robot parked facing a wall closer than its turning "
            "disk is only certified where its way out runs along that wall: the alcove and "
            "corridor robots keep a turning disk of room, and there the problem definition "
            "turns none on the spot. `" + g["command"] + "`, " + g["budget"] + ", two runs at a "
            "time; *solved*: the run reported a feasible plan and `mapp validate` agreed. "
            "*Turns / reverse*: robots the problem definition turns on the spot at the start / "
            "at the goal / drives backwards. " + GAP_WORDS + "\n\n"
            + table(LAYOUT_HEADER, _layout_rows(g)) + _merged(results)
            + "\n\n" + table(["instance", "robots", "solved", "plan", "epoch",
                               "arrival / bound", "wall s", "turns / reverse", "attempts",
                               "why not solved (report.json)"], rows))
