#!/usr/bin/env python3
"""A Zenoh router in a Python process (eclipse-zenoh's router mode), for a
cluster without zenohd (docs/cluster.md):

    .venv/bin/python scripts/zenoh_router.py --listen tcp/0.0.0.0:7447

The runtime, `hetbo ls` and the simulators then run in client mode with
`connect = ["tcp/<router host>:7447"]`. Prints one JSON `ready` line on
stdout when it listens and routes until SIGINT or SIGTERM.
"""

import argparse
import json
import signal
import sys
import threading

import zenoh


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", action="append", required=True, metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    args = p.parse_args(argv)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(args.listen))
    session = zenoh.open(conf)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(json.dumps({"ready": True, "mode": "router", "listen": args.listen, "zid": str(session.zid())}),
          flush=True)
    stop.wait()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
