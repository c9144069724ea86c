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
        "",
        "Where the ring's time goes (measured 2026-12-22 at commits 49bf387 to 797eff6, "
        "scenario1-8 over zenoh on two cores, timestamps in the coordinator and the agents): "
        "160 agent runs of about 18 ms each on one thread, and per turn about 0.3 ms from the "
        "coordinator to the agent, 0.4 ms back, 0.1 ms decoding and 0.3 ms encoding in the agent, "
        "0.8 ms in the coordinator (acceptance rule, decision, progress). An agent under the ring "
        "now evaluates its population on every core it may use (common/planner/threads.py; the "
        "plans are the same bits): alternating runs on the same machine gave 3.40 s and 3.34 s on "
        "one thread, 2.68 s and 2.88 s on two (medians of 5). The checkpoint's JSON and the "
        "store's transaction (about 4 ms an epoch) moved to a writer thread, and the dense check "
        "at the end reuses its NURBS bases (87 ms to 48 ms). This shared machine varies by a "
        "fifth from hour to hour: the same benchmark from a clean clone at 84d4d2e, in a slow "
        "spell (one thread then took 3.9-4.1 s), gave ring 3.17 s, parallel 2.19 s and 64 "
        "robots 56.8 s of epochs, so the ring's 3 s target holds on a quiet machine only.",
    ])
