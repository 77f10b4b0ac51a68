"""`pb-pursuit demo`, the headless job behind `make run`: three Tellos flown by their onboard controller through a
manoeuvre; a table of what each did and a PNG of the trajectories."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.markup import escape

from pb_pursuit.cli.output import add_json_option, check_outputs, console, fail, progress, write_result
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.atomic_write import save_figure
from pb_pursuit.common.vocabulary import PHYSICS

# (duration [s], body-frame command [vx, vy, vz, yaw_rate] per drone); drone 0 is the runner (white)
MANOEUVRE = (
    (1.5, [[0.0, 0.0, 0.5, 0.0]] * 3),                      # climb
    (1.2, [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0]]),  # fan out
    (3.0, [[0.5, 0.0, 0.0, 1.0], [0.5, 0.0, 0.0, -1.0], [0.0, 0.0, -0.3, 0.5]]),  # turn while flying
    (1.5, [[0.0, 0.0, 0.0, 0.0]] * 3),                      # stop and hover
)
START = np.array([[0.0, -1.0, 0.5], [-1.0, 0.0, 0.5], [1.0, 0.0, 0.5]])


def fly(physics: str = "full", progress=None) -> dict:
    """Fly the manoeuvre; returns time (T,), positions (T, 3, 3), velocities and rpy, and the contacts seen."""
    from pb_pursuit.core.simulator import Simulator  # here, so that the command line starts without PyBullet

    with Simulator(3, physics=physics, seed=0) as sim:
        sim.reset(START)
        times, pos, vel, rpy, contacts = [0.0], [START.copy()], [np.zeros((3, 3))], [np.zeros((3, 3))], set()
        for duration, cmd in MANOEUVRE:
            for _ in range(round(duration * sim.ctrl_hz)):
                sim.step(np.asarray(cmd, dtype=float))
                state = sim.state
                times.append(state.t)
                pos.append(state.pos)
                vel.append(state.vel)
                rpy.append(state.rpy)
                contacts.update(sim.contacts)
            if progress:
                progress()
    return {"t": np.array(times), "pos": np.array(pos), "vel": np.array(vel), "rpy": np.array(rpy),
            "contacts": sorted(contacts, key=str)}


def summary_rows(flight: dict) -> list[dict]:
    rows = []
    for i, name in enumerate(("runner", "chaser_0", "chaser_1")):
        p, v, rpy = flight["pos"][:, i], flight["vel"][:, i], flight["rpy"][:, i]
        rows.append({
            "drone": name,
            "final xyz [m]": ", ".join(f"{c:+.2f}" for c in p[-1]),
            "path [m]": float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))),
            "vmax [m/s]": float(np.max(np.linalg.norm(v, axis=1))),
            "tilt [deg]": float(np.degrees(np.max(np.hypot(rpy[:, 0], rpy[:, 1])))),
            "yawed [deg]": float(np.degrees(np.sum(np.abs(np.diff(np.unwrap(rpy[:, 2])))))),
        })
    return rows


def plot(flight: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.5))
    ax3d = fig.add_subplot(1, 2, 1, projection="3d")
    ax_v = fig.add_subplot(1, 2, 2)
    colours = ("0.35", "tab:blue", "tab:cyan")
    for i, (name, colour) in enumerate(zip(("runner", "chaser_0", "chaser_1"), colours)):
        p = flight["pos"][:, i]
        ax3d.plot(p[:, 0], p[:, 1], p[:, 2], color=colour, label=name)
        ax3d.scatter(*p[0], color=colour, marker="o")
        ax_v.plot(flight["t"], np.linalg.norm(flight["vel"][:, i], axis=1), color=colour, label=name)
    ax3d.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="Trajectories (o: start)")
    ax_v.set(xlabel="t [s]", ylabel="speed [m/s]", title="Speed under the onboard controller")
    ax_v.legend()
    ax_v.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def register(sub) -> None:
    parser = sub.add_parser("demo", help="fly three Tellos headless through a manoeuvre; table and PNG plot")
    parser.add_argument("--out", default="runs/demo", help="folder for trajectories.png (default runs/demo)")
    parser.add_argument("--physics", default="full", choices=PHYSICS)
    add_json_option(parser, "the table")
    parser.set_defaults(func=run)


def run(args) -> int:
    try:
        check_outputs(args, {"the plot": Path(args.out) / "trajectories.png"})
    except ValueError as exc:
        return fail(exc)
    with progress("flying three Tellos", len(MANOEUVRE)) as advance:
        flight = fly(physics=args.physics, progress=advance)
    rows = summary_rows(flight)
    console.print(results_table(f"Demo: {flight['t'][-1]:.1f} s, physics={args.physics}", rows))
    png = plot(flight, Path(args.out) / "trajectories.png")
    console.print(escape(f"contacts: {flight['contacts'] or 'none'}"))
    console.print(f"plot: {png}")
    write_result(args, {"duration_s": float(flight["t"][-1]), "drones": rows})
    return 0
