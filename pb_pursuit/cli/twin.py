"""`pb-pursuit twin`: the digital twin on its own, simulated Tellos on 127.0.0.x speaking SDK 2.0 in the flights'
8 x 7 x 4 m room, with their motion capture streamed to a UDP port, so that any flight script (a flight day
too) can be developed against the simulator first; prints each drone's address and where the poses go."""
from __future__ import annotations

import time

from pb_pursuit.cli.output import console, fail
from pb_pursuit.common.checks import check_positive


def register(sub) -> None:
    parser = sub.add_parser("twin", help="serve simulated Tellos (SDK 2.0 over UDP on 127.0.0.x) until Ctrl-C")
    parser.add_argument("--drones", type=int, default=3)
    parser.add_argument("--state-port", type=int, default=8890, help="where the drones send their state")
    parser.add_argument("--pose-port", type=int, default=9870, help="where the mocap frames go (127.0.0.1)")
    parser.add_argument("--bodies", type=lambda text: text.split(","), metavar="A,B,...",
                        help="the drones' rigid-body names in the stream (default: runner,chaser_0,chaser_1 for "
                             "3 drones, else their addresses)")
    parser.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pb_pursuit.game import FLIGHT_ARENA
    from pb_pursuit.sim2real.flight_day import FLIGHT_HOMES
    from pb_pursuit.sim2real.twin import TelloTwin

    flight_day = args.drones == len(FLIGHT_HOMES)  # parked where the flight-day file's homes are
    bodies = args.bodies or (["runner", "chaser_0", "chaser_1"] if flight_day else None)
    try:
        if args.seconds is not None:
            check_positive("--seconds", args.seconds)
        twin = TelloTwin(n_drones=args.drones, state_port=args.state_port, arena=FLIGHT_ARENA,
                         positions=[list(h) for h in FLIGHT_HOMES] if flight_day else None, pose_port=args.pose_port,
                         bodies=bodies)
    except (ValueError, OSError) as exc:
        return fail(exc)
    with twin:
        for k, ip in enumerate(twin.addresses):
            console.print(f"drone {k}: {ip}:{twin.cmd_port} (state to port {twin.state_port}), body {twin.bodies[k]}")
        console.print(f"mocap: poses streamed to 127.0.0.1:{args.pose_port}, read by "
                      f"MocapAdapter('stream', {{'port': {args.pose_port}}}) (a flight-day file: mocap: {{system: "
                      f"stream, params: {{port: {args.pose_port}}}}}); Ctrl-C stops")
        started = time.monotonic()
        try:
            while args.seconds is None or time.monotonic() - started < args.seconds:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    return 0
