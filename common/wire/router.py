"""`python -m common.wire.router -c FILE [-l ENDPOINT] [-e ENDPOINT]`: a zenoh router from the
eclipse-zenoh package, for a machine without zenohd (or without the eclipse/zenoh image): it
reads the same config files (deploy/zenoh/router*.json5: TLS, access control) and runs until
SIGTERM or Ctrl-C. `-l` and `-e` (repeatable) replace the file's listen and connect endpoints,
as ZENOH_ROUTER_ARGS gives them to zenohd.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m common.wire.router", description=__doc__
                                .splitlines()[0])
    p.add_argument("-c", "--config", required=True, help="zenoh router config file (json5)")
    p.add_argument("-l", "--listen", action="append", help="endpoint to listen on")
    p.add_argument("-e", "--connect", action="append", help="router to connect to")
    args = p.parse_args(argv)
    import zenoh
    try:
        config = zenoh.Config.from_file(args.config)
        config.insert_json5("mode", json.dumps("router"))
        if args.listen:
            config.insert_json5("listen/endpoints", json.dumps(args.listen))
        if args.connect:
            config.insert_json5("connect/endpoints", json.dumps(args.connect))
    except Exception as exc:   # zenoh raises ZError on a bad file
        print(f"router: {args.config}: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 1
    print(f"router: listening on {json.loads(config.get_json('listen/endpoints'))}",
          file=sys.stderr, flush=True)
    try:
        while not stop.wait(1.0):
            pass
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
