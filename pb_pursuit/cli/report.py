"""`pb-pursuit report RESULTS...`: the paper's real-flight table (the runner's success per chaser angle) and its
success-rate heatmap, from flight days (``results.jsonl``) or simulated evaluations (``eval --json``)."""
from __future__ import annotations

from pathlib import Path

from pb_pursuit.cli.output import add_json_option, check_outputs, console, fail, write_result
from pb_pursuit.cli.tables import results_table


def register(sub) -> None:
    parser = sub.add_parser("report", help="the runner's success per chaser angle and the success-rate heatmap "
                                           "from flight days (results.jsonl) or eval results (--json files)")
    parser.add_argument("results", nargs="+", metavar="RESULTS",
                        help="results.jsonl of a flight day, or the JSON of pb-pursuit eval")
    parser.add_argument("--out", default="runs/report", help="folder for heatmap.png (default runs/report)")
    add_json_option(parser, "the table and the heatmap's cells")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pb_pursuit.eval.flight_report import angle_table, heatmap_cells, plot_heatmap, read_episodes

    png = Path(args.out) / "heatmap.png"
    try:
        check_outputs(args, {"the heatmap": png}, tuple(args.results))
        given = [Path(path).resolve() for path in args.results]
        repeated = sorted({str(path) for path in args.results if given.count(Path(path).resolve()) > 1})
        if repeated:
            raise ValueError(f"{repeated} given more than once: its episodes would count twice")
        rows = read_episodes(args.results)
        if not rows:
            raise ValueError(f"no finished episodes in {', '.join(args.results)}")
    except (ValueError, FileNotFoundError) as exc:
        return fail(exc)
    table = angle_table(rows)
    shown = [{**row, "angle [deg]": f"{row['angle [deg]']:g}", "success rate": f"{row['success rate']:.1%}",
              "95% interval": "{:.0%}-{:.0%}".format(*row["95% interval"])} for row in table]
    console.print(results_table(f"runner success per chaser angle, {len(rows)} episodes", shown))
    plot_heatmap(rows, png, title=f"{len(rows)} episodes from {len(args.results)} file(s)")
    console.print(f"heatmap: {png}")
    write_result(args, {"episodes": len(rows), "per_angle": table, "heatmap_cells": heatmap_cells(rows),
                        "heatmap": str(png), "sources": list(args.results)})
    return 0
