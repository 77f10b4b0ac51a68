"""`pb-pursuit twin`: the digital twin on its own, simulated Tellos on 127.0.0.x speaking SDK 2.0, so that any
flight script can be developed against the simulator first; prints each drone's address and the mocap poses."""
from __future__ import annotations

import time

from pb_pursuit.cli.output import console, fail


def register(sub) -> None:
    parser = sub.add_parser("twin", help="serve simulated Tellos (SDK 2.0 over UDP on 127.0.0.x) until Ctrl-C")
    parser.add_argument("--drones", type=int, default=3)
    parser.add_argument("--state-port", type=int, default=8890, help="where the drones send their state")
    parser.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pb_pursuit.sim2real.twin import TelloTwin

    try:
        twin = TelloTwin(n_drones=args.drones, state_port=args.state_port)
    except (ValueError, OSError) as exc:
        return fail(exc)
    with twin:
        for k, ip in enumerate(twin.addresses):
            console.print(f"drone {k}: {ip}:{twin.cmd_port} (state to port {twin.state_port})")
        console.print("mocap: pb_pursuit.sim2real.MocapAdapter('twin', {'twin': twin}) in-process; Ctrl-C stops")
        started = time.monotonic()
        try:
            while args.seconds is None or time.monotonic() - started < args.seconds:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    return 0
