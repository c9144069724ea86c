"""The command lines of the service: `mapp serve`, `mapp submit`, `mapp jobs`, `mapp result`,
`mapp cancel` (docs/formats.md). Exit codes as `mapp run`'s."""
from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from common.wire.service_protocol import DEFAULT_ENDPOINT, DEFAULT_SERVICE, SERVICE_ID

COMMANDS = ("serve", "submit", "jobs", "result", "cancel")
EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2


def _common(p: argparse.ArgumentParser, *, serve: bool = False) -> None:
    if not serve:
        p.add_argument("--connect", default=os.environ.get("MAPP_SERVICE_CONNECT")
                       or DEFAULT_ENDPOINT, metavar="ENDPOINT",
                       help=f"the service's zenoh endpoint (default {DEFAULT_ENDPOINT})")
    p.add_argument("--config", help="zenoh config file (json5), e.g. for TLS")
    p.add_argument("--service", default=os.environ.get("MAPP_SERVICE") or DEFAULT_SERVICE,
                   metavar="ID", help=f"the service's id, its key space mapp/ID/** (default "
                                      f"{DEFAULT_SERVICE})")


def add_service_parsers(sub) -> None:
    from coordinator.arguments import add_planner_arguments, add_tracking_arguments
    serve = sub.add_parser("serve", help="a long-running planning service: warm agents, a "
                                         "job queue, results kept in a state folder")
    serve.add_argument("--listen", action="append", metavar="ENDPOINT",
                       help=f"embedded router's endpoint (default {DEFAULT_ENDPOINT})")
    serve.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help="use the router at ENDPOINT instead of embedding one")
    serve.add_argument("--state", help="state folder (default $XDG_STATE_HOME/mapp/ID, else "
                                       "~/.local/state/mapp/ID)")
    serve.add_argument("--agents", type=int, default=8, metavar="K",
                       help="warm agent processes started here (default 8; agents of other "
                            "hosts may join with mapp-agent --service ID)")
    serve.add_argument("--trackers", type=int, default=None, metavar="T",
                       help="warm tracker processes started here (default: as --agents)")
    serve.add_argument("--agent-wait", type=float, default=60.0,
                       help="seconds a job waits for its agents and trackers to be ready")
    _common(serve, serve=True)
    submit = sub.add_parser("submit", help="queue a planning job on a service")
    add_planner_arguments(submit)
    add_tracking_arguments(submit)
    submit.add_argument("-o", dest="out", help="output folder with --wait (as --out)")
    submit.add_argument("--wait", action="store_true",
                        help="wait for the job: its progress lines, files and exit code")
    _common(submit)
    jobs = sub.add_parser("jobs", help="list a service's jobs, their state and progress")
    _common(jobs)
    result = sub.add_parser("result", help="write a finished job's files")
    result.add_argument("job")
    result.add_argument("-o", "--out", help="output folder (default out/SCENARIO)")
    result.add_argument("--wait", action="store_true", help="wait for the job to finish")
    _common(result)
    cancel = sub.add_parser("cancel", help="stop a queued or running job")
    cancel.add_argument("job")
    _common(cancel)


def run_command(args) -> int:
    prog = f"mapp {args.command}"
    if not SERVICE_ID.match(args.service):
        print(f"{prog}: --service: {args.service!r} must match [A-Za-z0-9_-]{{1,64}}",
              file=sys.stderr)
        return EXIT_USAGE
    if args.command == "serve":
        from .serve_command import cmd_serve
        return cmd_serve(args)
    from .client import ServiceError
    try:
        return {"submit": cmd_submit, "jobs": cmd_jobs, "result": cmd_result,
                "cancel": cmd_cancel}[args.command](args, prog)
    except ServiceError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return exc.code


@contextmanager
def connected(args, prog: str):
    """A client of the service at --connect; ServiceError if it cannot be reached."""
    import zenoh
    from common.wire.session import make_config
    from common.wire.zenoh_bus import open_bus
    from .client import Client, ServiceError
    try:
        config = make_config(None if args.config else "client", connect=[args.connect],
                             config_file=args.config, connect_timeout_s=5.0)
    except Exception as exc:
        raise ServiceError(f"bad zenoh configuration: {exc}", EXIT_USAGE) from None
    try:
        with open_bus(config) as bus, Client(bus, args.service) as client:
            if not client.wait_service(15.0):   # a service that just started may be loading
                raise ServiceError(f"no service {args.service!r} at {args.connect} (start one "
                                   "with `mapp serve`)")
            yield client
    except zenoh.ZError as exc:
        raise ServiceError(f"cannot reach {args.connect}: {exc} (start a service with "
                           "`mapp serve`)") from None


def cmd_submit(args, prog: str) -> int:
    from common.world.scenario import ScenarioError
    from coordinator.arguments import load_planned_scenario
    from coordinator.outputs import default_output_folder, output_folder_problem
    from coordinator.pipeline import track_settings
    from .options import job_options
    try:
        scenario = load_planned_scenario(args)
        track = track_settings(args)
    except ScenarioError as exc:   # the same one line as `mapp run`
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out) if args.out else default_output_folder(scenario.name)
    if args.wait:
        problem = output_folder_problem(out)
        if problem:
            print(f"{prog}: {problem}", file=sys.stderr)
            return EXIT_USAGE
    with connected(args, prog) as client:
        answer, _ = client.ask("submit", scenario=scenario.to_dict(),
                               options=job_options(track, figures=not args.no_figures))
        job = answer["job"]
        print(job, flush=True)
        if not args.wait:
            return EXIT_OK
        return wait_and_write(client, job, out, prog)


def wait_and_write(client, job: str, out: Path, prog: str, *, quiet: bool = False) -> int:
    """Follow the job (its lines on stderr, unless quiet), then write its files to `out`;
    the job's exit code. Ctrl-C leaves the job running."""
    from .job import OUT
    progress = _printer(out)
    try:
        client.follow(job, (lambda msg: None) if quiet else
                      lambda msg: progress(msg["text"].replace(OUT, str(out)), msg.get("epoch")))
    except KeyboardInterrupt:
        print(f"\n{prog}: job {job} runs on: `mapp result {job} -o {out}` fetches it",
              file=sys.stderr)
        return EXIT_ERROR
    return fetch_into(client, job, out, prog, announce=quiet)


def fetch_into(client, job: str, out: Path, prog: str, *, announce: bool) -> int:
    from .client import write_files
    outcome, files = client.result(job)
    summary = outcome["summary"]
    if outcome["state"] in ("queued", "running"):
        print(f"{prog}: job {job} is {outcome['state']}{_progress(summary)}; --wait waits "
              "for it", file=sys.stderr)
        return EXIT_ERROR
    write_files(out, files)
    if announce or not files:
        what = ", ".join(files) or "no files"
        print(f"{prog}: job {job} {outcome['state']}"
              + (f" ({summary['error']})" if summary.get("error") else "")
              + f": wrote {what} to {out}", file=sys.stderr)
    return summary["exit_code"] if summary.get("exit_code") is not None else EXIT_ERROR


def _printer(out: Path):
    """The job's lines on stderr as `mapp run` prints them when not on a terminal."""
    def show(text: str, _epoch: int | None) -> None:
        sys.stderr.write(text + "\n")
        sys.stderr.flush()
    return show


def _progress(summary: dict) -> str:
    if summary["state"] != "running" or summary["epoch"] < 0:
        return ""
    return f" (epoch {summary['epoch']}/{summary['epochs']})"


def cmd_jobs(args, prog: str) -> int:
    with connected(args, prog) as client:
        answer, _ = client.ask("list")
    rows = [("job", "state", "scenario", "robots", "progress", "cost", "exit", "submitted")]
    for j in answer["jobs"]:
        cost = "" if j["cost"] is None else f"{j['cost']:.3f}"
        rows.append((j["id"], j["state"], j["name"], str(j["robots"]),
                     f"{max(j['epoch'], 0)}/{j['epochs']}" if j["epoch"] >= 0 else "-", cost,
                     "" if j["exit_code"] is None else str(j["exit_code"]),
                     time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(j["submitted"]))))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
    pool = answer.get("pool") or {}
    if pool:
        print("pool: " + ", ".join(f"{idle} of {total} {kind}s idle"
                                   for kind, (idle, total) in pool.items()), file=sys.stderr)
    return EXIT_OK


def cmd_result(args, prog: str) -> int:
    from coordinator.outputs import default_output_folder, output_folder_problem
    with connected(args, prog) as client:
        listing, _ = client.ask("list")
        job = next((j for j in listing["jobs"] if j["id"] == args.job), None)
        if job is None:
            print(f"{prog}: no job {args.job!r}", file=sys.stderr)
            return EXIT_USAGE
        out = Path(args.out) if args.out else default_output_folder(job["name"])
        problem = output_folder_problem(out)
        if problem:
            print(f"{prog}: {problem}", file=sys.stderr)
            return EXIT_USAGE
        if args.wait:
            return wait_and_write(client, args.job, out, prog, quiet=True)
        return fetch_into(client, args.job, out, prog, announce=True)


def cmd_cancel(args, prog: str) -> int:
    with connected(args, prog) as client:
        answer, _ = client.ask("cancel", job=args.job)
    job, was = answer["jobs"][0], answer.get("was")
    if was == "queued":
        print(f"{prog}: job {job['id']} cancelled", file=sys.stderr)
        return EXIT_OK
    if was == "running":
        print(f"{prog}: job {job['id']} is being stopped", file=sys.stderr)
        return EXIT_OK
    print(f"{prog}: job {job['id']} is {job['state']} already"
          + (f" (exit code {job['exit_code']})" if job["exit_code"] is not None else ""),
          file=sys.stderr)
    return EXIT_ERROR
