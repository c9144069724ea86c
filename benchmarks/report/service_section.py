"""Section 10 of docs/benchmarks.md: the planning service (`mapp serve`) against its issue."""
from __future__ import annotations

from .markdown import num, table


def service_section(results: dict) -> str:
    s = results.get("service")
    if not s:
        return "_not measured yet: `python -m benchmarks --only service`_"
    from ..suites.service import summary_lines
    lat, sc = s["latency"], s["scaling"]
    rows = [[f"{lat['scenario']}, {sched}", num(lat[sched]["submit_to_plan_s"]["median"]),
             num(lat[sched]["epochs_s"]["median"]), "<= 3 s"]
            for sched in ("ring", "parallel")]
    rows.append([f"{sc['n']} robots, parallel, pool of {sc['n']}", num(sc["submit_to_plan_s"]),
                 num(sc["epochs_s"]), "epochs < 60 s"])
    meta = s.get("meta") or {}
    commit = meta.get("commit") or (results.get("machine") or {}).get("commit", "?")
    cpu = f" on {meta['cpu']}" if meta.get("cpu") else ""
    return "\n".join([
        f"Measured {meta.get('date', '?')} at commit {commit}{cpu}. "
        "`python -m benchmarks --only service` (alone; it prints these lines). Submit to plan is "
        "measured by a client in the benchmark's process: submit, every progress line, the files; "
        "the pool is warm (its agents have taken the scenario once).",
        "",
        table(["job", "submit to plan s", "its epochs s", "target"], rows),
        "",
        *[f"- {line}" for line in summary_lines(s)],
    ])
