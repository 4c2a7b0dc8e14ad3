"""The ``eventkit`` command line: thin wrappers over library functions.

Every subcommand parses its arguments and calls library code. Bad input never produces a
traceback: the error is printed as one line ``eventkit: error: ...`` on stderr and the exit
status is 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from eventkit._version import __version__
from eventkit.errors import EventkitError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line like every other error."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        _fail(f"{message} (see '{self.prog} --help')")


def _fail(message: str) -> None:
    print(f"eventkit: error: {' '.join(str(message).split())}", file=sys.stderr)
    raise SystemExit(EXIT_USAGE)


def _add_convert(sub) -> None:
    from eventkit.importers import FORMATS

    p = sub.add_parser("convert", help="import a real recording into an eventkit .h5",
                       description="Import AEDAT 2/4, EVT 2/3, text, .npy, DSEC or v2e "
                       "recordings into an eventkit recording (schema 1).")
    p.add_argument("input", help="input file")
    p.add_argument("output", help="output .h5 file")
    p.add_argument("--format", default="auto", choices=("auto", *FORMATS),
                   help="input format (default: detected from the content)")
    _add_sensor_flags(p)
    p.add_argument("--sort", action="store_true",
                   help="sort events by time instead of refusing decreasing timestamps")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    p.add_argument("--compression", default="blosc-lz4",
                   choices=("blosc-lz4", "blosc-zstd", "gzip", "none"))
    p.set_defaults(func=_cmd_convert)


def _add_sensor_flags(p) -> None:
    p.add_argument("--width", type=int, help="sensor width (px), if the file does not say")
    p.add_argument("--height", type=int, help="sensor height (px), if the file does not say")


def _cmd_convert(args) -> int:
    from eventkit.convert import convert

    result = convert(args.input, args.output, format=args.format, width=args.width,
                     height=args.height, sort=args.sort, force=args.force,
                     compression=args.compression)
    print(f"wrote {result.path}: {result.events} events, {result.width}x{result.height}, "
          f"from {result.format}")
    return 0


def _add_info(sub) -> None:
    from eventkit.importers import FORMATS

    p = sub.add_parser("info", help="summarise a recording or any importable file")
    p.add_argument("file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--format", default="auto", choices=("auto", *FORMATS))
    _add_sensor_flags(p)
    p.set_defaults(func=_cmd_info)


def _cmd_info(args) -> int:
    from eventkit.info import info

    summary = info(args.file, format=args.format, width=args.width, height=args.height)
    if args.json:
        print(json.dumps(summary))
        return 0
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        if isinstance(value, float):
            value = f"{value:,.6g}"
        elif isinstance(value, int) and not isinstance(value, bool):
            value = f"{value:,}"
        elif isinstance(value, list | dict):
            value = json.dumps(value)
        print(f"{key:<{width}}  {value}")
    return 0


def _add_record(sub) -> None:
    p = sub.add_parser("record", help="record a closed-loop snake run in MuJoCo",
                       description="Simulate the snake crawling toward a pole, seeing only "
                       "through an emulated DVS and steering by the online perception chain; "
                       "write everything into a schema-1 recording.")
    p.add_argument("--scene", default="paper-case2",
                   help="paper-case1, paper-case2 or random (default paper-case2)")
    p.add_argument("--duration", type=float, default=120.0, help="time limit, simulated s")
    p.add_argument("--out", required=True, help="output .h5 file")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dvs", default="clean", choices=("clean", "realistic"))
    p.add_argument("--renderer", default="auto", choices=("auto", "egl", "raycast"))
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, e.g. sim.head_stabilisation=gyro")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    p.set_defaults(func=_cmd_record)


def _cmd_record(args) -> int:
    from eventkit.h5out import check_output_path

    check_output_path(args.out, force=args.force)  # before minutes of simulation
    from recorders.loop import RecordConfig, record

    config = RecordConfig(scene=args.scene, duration_s=args.duration, seed=args.seed,
                          dvs=args.dvs, renderer=args.renderer)
    result = record(config, args.out, sets=args.sets, force=args.force)
    t = result.timers
    print(f"real-time factor {result.t_s / result.wall_s:.2f} (physics {t['physics']:.1f} s, "
          f"render {t['render']:.1f} s, emulate {t['emulate']:.1f} s, "
          f"perception {t['perception']:.1f} s, io {t['io']:.1f} s)")
    print(result.summary())
    return 130 if result.reason == "interrupted" else 0


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="measure throughput (see docs/performance.md)")
    p.add_argument("which", choices=("io", "snn", "dvs", "record", "all"))
    p.add_argument("--events", type=int, help="size of the generated stream")
    p.add_argument("--json", action="store_true", help="print rows as JSON lines")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args) -> int:
    from eventkit.benchmarks import run_benchmarks

    rows = run_benchmarks(args.which, n_events=args.events)
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        import pandas as pd

        table = pd.DataFrame(rows)
        if "machine" in table:
            print(f"machine: {table.pop('machine').iloc[0]}")
        for _, group in table.groupby("benchmark", sort=False):
            print(group.dropna(axis=1, how="all").to_string(index=False))
    return 0


def _add_replay(sub) -> None:
    p = sub.add_parser("replay", help="run recordings through the SNN and pole stages",
                       description="Replay recordings (or any importable file) through the "
                       "perception stages and write <name>.replay.h5.")
    p.add_argument("files", nargs="+", metavar="FILE", help="recordings or importable files")
    p.add_argument("--stage", default="pole", choices=("snn", "pole", "depth", "control"),
                   help="last stage to run; earlier stages run too (default: pole)")
    p.add_argument("--out", help="output .h5 (one input) or folder for <name>.replay.h5 "
                   "(default: beside each input)")
    p.add_argument("--slot-ms", type=float, help="pole time slot, ms (default 50)")
    p.add_argument("--detector", choices=("snn", "opencv"),
                   help="line detector: the spiking network (default) or OpenCV's HoughLines")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, e.g. snn.threshold=30 or pole.method=paper")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    _add_sensor_flags(p)
    p.set_defaults(func=_cmd_replay)


def _cmd_replay(args) -> int:
    from pipelines.replay import replay_file

    for path in args.files:
        r = replay_file(path, stage=args.stage, out=args.out, sets=args.sets,
                        slot_ms=args.slot_ms, detector=args.detector, force=args.force,
                        width=args.width, height=args.height, many=len(args.files) > 1)
        rows = ", ".join(f"{n} {g}" for g, n in r.rows.items())
        speed = r.duration_s / r.seconds if r.seconds > 0 else float("inf")
        print(f"wrote {r.output}: {rows} from {r.events} events "
              f"({r.duration_s:.2f} s of data in {r.seconds:.2f} s, {speed:.1f}x real time)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to document the CLI)."""
    parser = _Parser(prog="eventkit", description="Event-camera recordings, a spiking Hough "
                     "network and pole tracking for a snake robot with a DVS.")
    parser.add_argument("--version", action="version", version=f"eventkit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add in (_add_convert, _add_info, _add_replay, _add_record, _add_bench):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except EventkitError as e:
        _fail(str(e))
    except (FileNotFoundError, IsADirectoryError, PermissionError) as e:
        _fail(f"{e.filename or ''}: {e.strerror or e}")
    except KeyboardInterrupt:
        print("eventkit: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
