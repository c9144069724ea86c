"""The map suite: every instance of benchmarks/map_family.py planned by `mapp run` (agent
processes over zenoh, default settings), judged by `mapp validate` and by an independent check
of every curve against the raw image's blocked cells."""
from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ..runner import mapp_command, run_measured
from .config import BenchConfig, arrival_gap, gap_stats, stats

MAP_SEED = 1
MAP_TIMEOUT_S = 1800.0
RAW_STEP = 0.005      # m between the raw check's samples along a curve


def maps(cfg: BenchConfig) -> dict:
    """Every map instance once, one at a time (the times before epoch 0 are the point)."""
    from ..map_family import write_instances

    records = write_instances(cfg.workdir / "maps", cfg.quick, log=cfg.note)
    rows = [_map_case(cfg, rec) for rec in records]
    return {"command": "mapp run FILE --no-track --no-figures --seed "
                       f"{MAP_SEED}; mapp validate plan.json; the raw-image check",
            "budget": "default settings", "instances": "quick" if cfg.quick else "full",
            "manifest": records, "rows": rows, "summary": map_summary(rows)}


def _map_case(cfg: BenchConfig, record: dict) -> dict:
    out = cfg.workdir / "runs" / f"map-{record['name']}"
    shutil.rmtree(out, ignore_errors=True)
    argv = [*mapp_command(), "run", record["file"], "--no-track", "--no-figures",
            "--seed", str(MAP_SEED), "--out", str(out)]
    m = run_measured(argv, out, timeout_s=MAP_TIMEOUT_S)
    rep = m.report or {}
    valid, raw, verdict = False, None, []
    if (out / "plan.json").exists():
        check = subprocess.run([*mapp_command(), "validate", str(out / "plan.json")],
                               capture_output=True, text=True, timeout=600)
        valid = check.returncode == 0
        verdict = (check.stdout + check.stderr).strip().splitlines()
        raw = raw_image_clearance(out / "plan.json", Path(record["file"]))
    timing = rep.get("timing") or {}
    planner = {}
    if (out / "plan.json").exists():
        import json
        planner = json.loads((out / "plan.json").read_text())["scenario"]["planner"]
    epoch0_after_ready = (timing["epoch0_s"] - timing["agents_ready_s"]
                          if {"epoch0_s", "agents_ready_s"} <= timing.keys() else None)
    raw_ok = raw is not None and raw["ok"]
    row = {"name": record["name"], "map": record["map"], "robots": record["robots"],
           "returncode": m.returncode, "feasible": rep.get("feasible"), "valid": valid,
           "raw_ok": raw_ok, "raw_margin_m": None if raw is None else raw["margin_m"],
           "solved": bool(rep.get("feasible")) and valid and raw_ok,
           "method": rep.get("method", "coevolution"),
           "epochs_to_feasible": rep.get("epochs_to_feasible"), "cost": rep.get("cost"),
           **arrival_gap(rep), "timing": timing, "epoch0_after_ready_s": epoch0_after_ready,
           "epoch0_wall_s": (m.extra.get("phases") or {}).get("epoch0_s"),
           "free_points_of": planner.get("free_points_of"),
           "cpu_s": m.cpu_s, "wall_s": m.wall_s, "max_rss_mb": m.tree_maxrss_mb,
           "violations": [v for v in verdict if v.startswith("violation")][:5],
           "error": None if m.returncode in (0, 3) else m.stderr_tail[-800:]}
    cfg.note(f"map {record['name']}: solved {row['solved']} by {row['method']}, "
             f"epoch 0 {epoch0_after_ready} s after the agents were ready, "
             f"wall {m.wall_s:.1f} s, cost {row['cost']}")
    return row


def map_summary(rows: list[dict]) -> dict:
    summary = {}
    for name in sorted({r["map"] for r in rows}, key=[r["map"] for r in rows].index):
        mine = [r for r in rows if r["map"] == name]
        solved = [r for r in mine if r["solved"]]
        summary[name] = {
            "instances": len(mine), "solved": len(solved), "rate": len(solved) / len(mine),
            "robots": sorted({r["robots"] for r in mine}),
            "by_coevolution": sum(1 for r in solved if r["method"] == "coevolution"),
            "epoch0_after_ready_s": stats(r["epoch0_after_ready_s"] for r in mine
                                          if r["epoch0_after_ready_s"] is not None),
            "agents_ready_s": stats(r["timing"].get("agents_ready_s") for r in mine
                                    if r["timing"].get("agents_ready_s") is not None),
            "wall_s": stats(r["wall_s"] for r in mine),
            "cost_solved": stats(r["cost"] for r in solved),
            "arrival_over_bound": gap_stats(r.get("arrival_over_bound") for r in solved),
            "errors": sum(1 for r in mine if r["error"]),
        }
    return summary


# --- the raw-image check ---------------------------------------------------------------------
def raw_image_clearance(plan_path: Path, scenario_path: Path) -> dict:
    """Every curve of the plan, rebuilt with geomdl and sampled every RAW_STEP, against the
    blocked cells of the map's own image classified here (map_server's trinary rule, unknown
    blocked), with none of mapp's geometry: ok when every sample keeps rho - RAW_STEP / 2
    from every blocked square (what lies between samples is then clear by Lipschitz)."""
    import json
    import tomllib

    import yaml
    from geomdl import NURBS
    from PIL import Image
    from scipy.spatial import cKDTree

    plan = json.loads(plan_path.read_text())
    scenario = tomllib.loads(scenario_path.read_text())
    map_yaml = (scenario_path.parent / scenario["obstacles"][0]["map"]).resolve()
    meta = yaml.safe_load(map_yaml.read_text())
    img = np.asarray(Image.open(map_yaml.parent / meta["image"]).convert("L"), float) / 255.0
    occ = 1.0 - img
    blocked = ~(occ < meta["free_thresh"]) | (np.rint(img * 255) == 205)
    res = float(meta["resolution"])
    ox, oy = meta["origin"][:2]
    rows, cols = np.nonzero(blocked)
    centres = np.stack([ox + (cols + 0.5) * res,
                        oy + (img.shape[0] - 1 - rows + 0.5) * res], -1)
    tree = cKDTree(centres)
    worst = math.inf
    for entry in plan["robots"]:
        rho = next(r["safety_radius"] for r in plan["scenario"]["robots"]
                   if r["id"] == entry["id"])
        curve = NURBS.Curve()
        curve.degree = entry["degree"]
        curve.ctrlptsw = [[x * w, y * w, w] for (x, y), w in zip(entry["control_points"],
                                                                 entry["weights"])]
        curve.knotvector = entry["knots"]
        curve.sample_size = max(200, int(entry["length"] / RAW_STEP) + 1)
        pts = np.asarray(curve.evalpts)[:, :2]
        near = tree.query_ball_point(pts, rho + res)
        for p, idx in zip(pts, near):
            if not idx:
                continue
            c = centres[idx]
            dx = np.maximum(np.abs(p[0] - c[:, 0]) - res / 2, 0.0)
            dy = np.maximum(np.abs(p[1] - c[:, 1]) - res / 2, 0.0)
            worst = min(worst, float(np.hypot(dx, dy).min()) - rho)
    return {"ok": worst >= -RAW_STEP / 2, "margin_m": None if math.isinf(worst) else worst}
