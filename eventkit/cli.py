"""The ``eventkit`` command line: thin wrappers over library functions.

Every subcommand parses its arguments and calls library code. Bad input never produces a
traceback: the error is printed as one line ``eventkit: error: ...`` on stderr and the exit
status is 2.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

from eventkit._version import __version__
from eventkit.errors import EventkitError, os_error_text, printable

EXIT_USAGE = 2


INSTALLED = "<installed detectors>"
"""Stands in a help text for the installed ``eventkit.detectors`` entry points: they are
looked up only when a help is printed (the scan costs every command ~40 ms)."""


class _HelpFormatter(argparse.HelpFormatter):
    def _get_help_string(self, action) -> str:
        text = super()._get_help_string(action) or ""
        if INSTALLED in text:
            from eventkit.perception.stage import installed_detectors

            text = text.replace(INSTALLED, ", ".join(sorted(installed_detectors())) or "none")
        return text


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line like every other error, and helps name the
    installed detectors (:data:`INSTALLED`)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D401 - argparse's hook
        _fail(f"{message} (see '{self.prog} --help')")


def _fail(message: str) -> None:
    print(f"eventkit: error: {printable(' '.join(str(message).split()))}", file=sys.stderr)
    raise SystemExit(EXIT_USAGE)


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (a count of events cannot be 0 or negative)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _add_convert(sub) -> None:
    from eventkit.io.export import EXPORT_FORMATS
    from eventkit.io.importers import FORMATS

    p = sub.add_parser("convert", help="import a real recording into an eventkit .h5, or "
                       "export it", description="Import AEDAT 2/4, EVT 2/3, text, .npy, DSEC "
                       "or v2e recordings into an eventkit recording (schema 1), or export any "
                       "of them to AEDAT 4.0, EVT 2.0/3.0, .npy or text (--to).")
    p.add_argument("input", help="input file")
    p.add_argument("output", help="output file: .h5 (eventkit), .aedat4, .raw (with --to), "
                   ".npy, .txt or .csv")
    p.add_argument("--format", default="auto", choices=("auto", *FORMATS),
                   help="input format (default: detected from the content)")
    p.add_argument("--to", choices=EXPORT_FORMATS,
                   help="output format (default: from the output's extension; a .raw needs "
                   "evt2 or evt3)")
    _add_sensor_flags(p)
    p.add_argument("--sort", action="store_true",
                   help="sort events by time instead of refusing decreasing timestamps")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    from eventkit.io.compression import COMPRESSIONS, DEFAULT_COMPRESSION

    p.add_argument("--compression", default=DEFAULT_COMPRESSION, choices=COMPRESSIONS,
                   help=_compression_help(COMPRESSIONS, DEFAULT_COMPRESSION))
    p.set_defaults(func=_cmd_convert)


def _compression_help(choices: Sequence[str], default: str) -> str:
    """``--compression``'s help: each name with its codec and level from the writer's table
    (:data:`eventkit.io.compression.BLOSC_CODECS`), so that the help cannot drift from what
    is written."""
    from eventkit.io.compression import BLOSC_CODECS

    plain = {"gzip": "readable without hdf5plugin", "none": "uncompressed"}
    named = []
    for name in choices:
        if name in BLOSC_CODECS:
            cname, level = BLOSC_CODECS[name]
            named.append(f"{name} (Blosc, {cname} level {level})")
        else:  # a name new to the writer still shows, without a description
            named.append(f"{name} ({plain[name]})" if name in plain else name)
    return f"dataset compression: {', '.join(named)}; default {default} (docs/format.md)"


def _add_sensor_flags(p) -> None:
    p.add_argument("--width", type=int, help="sensor width (px), if the file does not say")
    p.add_argument("--height", type=int, help="sensor height (px), if the file does not say")


def _cmd_convert(args) -> int:
    from eventkit.io.convert import convert

    result = convert(args.input, args.output, format=args.format, width=args.width,
                     height=args.height, sort=args.sort, force=args.force,
                     compression=args.compression, to=args.to)
    print(f"wrote {result.path}: {result.events} events, {result.width}x{result.height}, "
          f"from {result.format}")
    return 0


def _add_info(sub) -> None:
    from eventkit.io.importers import FORMATS

    p = sub.add_parser("info", help="summarise a recording or any importable file")
    p.add_argument("file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--format", default="auto", choices=("auto", *FORMATS))
    _add_sensor_flags(p)
    p.set_defaults(func=_cmd_info)


def _cmd_info(args) -> int:
    from eventkit.io.info import info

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
    p.add_argument("--scene", default="paper-case2", metavar="NAME|FILE",
                   help="paper-case1, paper-case2, random, clutter (default paper-case2), a "
                   "scene file .json (docs/simulator.md, 'Scene files') or a recording .h5 "
                   "whose scene is reused")
    p.add_argument("--duration", type=float, default=120.0, help="time limit, simulated s")
    p.add_argument("--out", required=True, help="output .h5 file")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dvs", default="clean", choices=("clean", "realistic"))
    p.add_argument("--renderer", default="auto", choices=("auto", "egl", "raycast"))
    _add_detector_flag(p)
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, e.g. sim.head_stabilisation=gyro")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    p.set_defaults(func=_cmd_record)


def _cmd_record(args) -> int:
    from eventkit.io.publish import check_output_path

    check_output_path(args.out, force=args.force)  # before minutes of simulation
    from recorders.loop import RecordConfig, record

    config = RecordConfig(scene=args.scene, duration_s=args.duration, seed=args.seed,
                          dvs=args.dvs, renderer=args.renderer)
    sets = ([f"perception.detector={args.detector}"] if args.detector else []) + args.sets
    result = record(config, args.out, sets=sets, force=args.force)
    t = result.timers
    print(f"real-time factor {result.t_s / result.wall_s:.2f} (physics {t['physics']:.1f} s, "
          f"render {t['render']:.1f} s, emulate {t['emulate']:.1f} s, "
          f"perception {t['perception']:.1f} s, io {t['io']:.1f} s)")
    print(result.summary())
    return 130 if result.reason == "interrupted" else 0


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="measure throughput (see docs/performance.md)")
    p.add_argument("which", choices=("io", "snn", "dvs", "record", "replay", "all"))
    p.add_argument("--events", type=_positive_int, help="size of the generated stream")
    p.add_argument("--json", action="store_true", help="print rows as JSON lines")
    p.add_argument("--markdown", action="store_true",
                   help="print one summary table in Markdown (docs/performance.md)")
    p.add_argument("--save", metavar="ROWS.json",
                   help="also write every row, with all its fields, as a JSON list")
    p.set_defaults(func=_cmd_bench)


def _bench_dvs(n_events: int | None) -> list[dict]:
    from recorders import dvs  # no MuJoCo: the emulator works on any frames

    return dvs.bench()


def _bench_record(n_events: int | None) -> list[dict]:
    from recorders import bench  # MuJoCo: imported only when asked

    return bench.run()


def _bench_replay(n_events: int | None) -> list[dict]:
    from pipelines import bench

    return bench.run()


BENCH_RUNNERS = {"dvs": _bench_dvs, "record": _bench_record, "replay": _bench_replay}
"""The benchmark groups outside the core (:mod:`eventkit.benchmarks` has io and snn)."""


def _cmd_bench(args) -> int:
    from eventkit.benchmarks import run_benchmarks, save_path

    save = save_path(args.save) if args.save else None  # before minutes of work
    rows = run_benchmarks(args.which, n_events=args.events, runners=BENCH_RUNNERS)
    if save is not None:
        from eventkit.io.publish import written_atomically

        with written_atomically(save) as tmp:
            tmp.write_text(json.dumps(rows, indent=1) + "\n")
    if args.markdown:
        from eventkit.benchmarks import summary_markdown

        print(summary_markdown(rows))
        return 0
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        import pandas as pd

        table = pd.DataFrame(rows)
        if "machine" in table:
            print(f"machine: {table.pop('machine').iloc[0]}")
        for _, group in table.groupby("benchmark", sort=False):
            _print_table(group)
    return 0


def _add_executor_flags(p) -> None:
    p.add_argument("--executor", default="serial", choices=("serial", "processes", "dask"),
                   help="where tasks run: here, a local process pool, or Dask")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default: start a LocalCluster)")
    p.add_argument("--resume", action="store_true",
                   help="skip recordings whose complete output already exists")


def _add_stage_flag(p, default: str) -> None:
    from eventkit.perception.stage import REPLAY_STAGES

    p.add_argument("--stage", default=default, choices=REPLAY_STAGES,
                   help=f"last stage to run; earlier stages run too (default: {default})")


DETECTOR_HELP = ("the detector: snn (the spiking network, default), opencv (HoughLines on "
                 "event frames), MODULE:NAME (a plugin, docs/benchmark.md) or an installed "
                 f"eventkit.detectors entry point (installed: {INSTALLED}); its parameters: "
                 "--set detector.KEY=VALUE")


def _add_detector_flag(p, *, many: bool = False) -> None:
    if many:
        p.add_argument("--detector", dest="detectors", action="append", default=[],
                       metavar="NAME", help=DETECTOR_HELP + "; repeat to compare")
    else:
        p.add_argument("--detector", metavar="NAME", help=DETECTOR_HELP)


def _add_replay(sub) -> None:
    p = sub.add_parser("replay", help="run recordings through the perception stages",
                       description="Replay recordings (or any importable file) through the "
                       "perception stages and write <name>.replay.h5; with ground truth, "
                       "measure each stage (docs/metrics.md).")
    p.add_argument("files", nargs="+", metavar="FILE", help="recordings or importable files")
    _add_stage_flag(p, "pole")
    p.add_argument("--out", help="output .h5 (one input) or folder for <name>.replay.h5 "
                   "(default: beside each input)")
    p.add_argument("--metrics", metavar="TABLE", help="write the metrics table (.csv or .json)")
    p.add_argument("--rrd", metavar="OUT.rrd", help="write a rerun timeline (one input)")
    p.add_argument("--slot-ms", type=float, help="pole time slot, ms (default 50)")
    _add_detector_flag(p)
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, e.g. snn.threshold=30 or pole.method=paper")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    _add_executor_flags(p)
    _add_sensor_flags(p)
    p.set_defaults(func=_cmd_replay)


def _early_sets(args) -> list[str]:
    sets = []
    if args.slot_ms is not None:
        sets += [f"pole.slot_ms={args.slot_ms}", f"framehough.slot_ms={args.slot_ms}"]
    if args.detector is not None:
        sets.append(f"perception.detector={args.detector}")
    return sets + list(args.sets)


def _print_table(table) -> None:
    """Print a table of rows (pandas) without its empty columns, then what it wrote."""
    columns = [c for c in table.columns if c != "output"]
    print(table[columns].dropna(axis=1, how="all").to_string(index=False))
    if "output" in table:
        for _, row in table.iterrows():
            if row.get("status") == "ok":
                print(f"wrote {row['output']}")


def _write_metrics(table, path: str | None) -> None:
    if path:
        from pipelines.metrics import write_table

        write_table(table, path)
        print(f"wrote {path}")


def _report_failures(table) -> int:
    if "status" not in table or not (table["status"] == "failed").any():
        return 0
    failed = table[table["status"] == "failed"]
    for _, row in failed.iterrows():
        print(f"eventkit: error: {row['file']}: {row['error']}", file=sys.stderr)
    print(f"eventkit: {len(failed)} of {len(table)} tasks failed", file=sys.stderr)
    return 1


def _cmd_replay(args) -> int:
    from pipelines.batch import replay_many

    if args.rrd and len(args.files) > 1:
        _fail("--rrd takes one input file; run replay once per file for several timelines")
    table = replay_many(args.files, stage=args.stage, out=args.out, sets=_early_sets(args),
                        executor=args.executor, workers=args.workers,
                        scheduler=args.scheduler, resume=args.resume, force=args.force,
                        width=args.width, height=args.height)
    if len(table) == 1 and table["status"].iloc[0] == "failed":
        _fail(table["error"].iloc[0])  # one input: its error is the command's error
    _print_table(table)
    _write_metrics(table, args.metrics)
    if args.rrd:
        from pipelines.replay import output_path
        from pipelines.rrd import write_rrd

        replayed = output_path(Path(args.files[0]), args.out, mkdir=False)  # as written
        rrd = write_rrd(args.files[0], replayed, args.rrd, force=args.force)
        print(f"wrote {rrd}")
    return _report_failures(table)


def _add_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="replay a folder of recordings over a parameter grid")
    p.add_argument("folder", metavar="DIR", help="folder of recordings (*.h5)")
    p.add_argument("--set", dest="grid", action="append", default=[], metavar="KEY=V1,V2",
                   help="a grid axis, e.g. snn.threshold=30,40,50 (repeatable)")
    _add_stage_flag(p, "control")
    p.add_argument("--out", help="output folder (default DIR/sweep)")
    p.add_argument("--metrics", metavar="TABLE", help="write the table (.csv or .json)")
    _add_executor_flags(p)
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args) -> int:
    from pipelines.batch import best_per_metric, parse_grid, sweep

    if not args.grid:
        _fail("sweep needs at least one --set KEY=V1,V2")
    table = sweep(args.folder, args.grid, out=args.out, stage=args.stage,
                  executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                  resume=args.resume)
    _print_table(table)
    _write_metrics(table, args.metrics)
    best = best_per_metric(table, list(parse_grid(args.grid)[0]))
    if len(best):
        print("best parameter set per metric:")
        _print_table(best)
    return _report_failures(table)


def _add_figures(sub) -> None:
    p = sub.add_parser("figures", help="the paper's Figures 5, 7 and 8 for a recording")
    p.add_argument("file", metavar="FILE", help="a recording made by eventkit record")
    p.add_argument("--out", required=True, help="folder for the PNGs")
    p.add_argument("--replay", help="its replay (default: the recording's /online groups)")
    p.set_defaults(func=_cmd_figures)


def _cmd_figures(args) -> int:
    import warnings

    from pipelines.figures import FigureSkippedWarning, make_figures

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FigureSkippedWarning)
        paths = make_figures(args.file, args.out, replay_path=args.replay)
    for w in caught:
        if issubclass(w.category, FigureSkippedWarning):
            print(f"eventkit: skipped: {w.message}", file=sys.stderr)
    for path in paths:
        print(f"wrote {path}")
    return 0


def _add_view(sub) -> None:
    p = sub.add_parser("view", help="open a rerun timeline (.rrd) in the viewer")
    p.add_argument("file", metavar="FILE.rrd")
    p.add_argument("--web", action="store_true", help="serve the web viewer instead")
    p.set_defaults(func=_cmd_view)


def _cmd_view(args) -> int:
    from pipelines.rrd import view

    view(args.file, web=args.web)
    return 0


def _add_dataset(sub) -> None:
    p = sub.add_parser("dataset", help="build or evaluate a named suite of recordings")
    dsub = p.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    dsub.required = True
    b = dsub.add_parser("build", help="record a suite (complete files are skipped)")
    b.add_argument("name", help="a suite of datasets/suites.json: paper, random-20, "
                   "clutter-20, ...")
    b.add_argument("--out", required=True, help="folder for the recordings")
    b.add_argument("--force", action="store_true", help="record complete files again")
    b.add_argument("--dvs", default="clean", choices=("clean", "realistic"),
                   help="DVS emulator preset (default clean)")
    _add_detector_flag(b)
    b.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a recorder parameter, as in eventkit record")
    _add_executor_flags(b)
    b.set_defaults(func=_cmd_dataset_build)
    e = dsub.add_parser("eval", help="score detectors on a folder of recordings",
                        description="Replay a folder of recordings through each --detector "
                        "(or, with --closed-loop, record its scenes again with each one "
                        "steering) and print their metrics and a leaderboard.")
    e.add_argument("folder", metavar="DIR")
    e.add_argument("--metrics", metavar="TABLE", help="write the table (.csv or .json)")
    _add_stage_flag(e, "all")
    _add_detector_flag(e, many=True)
    e.add_argument("--closed-loop", action="store_true",
                   help="record each recording's scene again with the detector steering "
                   "(into DIR/closed-loop/<detector>/) and score those runs")
    e.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    _add_executor_flags(e)
    e.set_defaults(func=_cmd_dataset_eval)


def _cmd_dataset_build(args) -> int:
    from datasets.suites import build_suite

    sets = ([f"perception.detector={args.detector}"] if args.detector else []) + args.sets
    results = build_suite(args.name, args.out, force=args.force, dvs=args.dvs, sets=sets,
                          executor=args.executor, workers=args.workers,
                          scheduler=args.scheduler)
    failed = [r for r in results if not r.ok]
    for r in failed:
        print(f"eventkit: error: {r.key}: {r.error}", file=sys.stderr)
    if failed:
        print(f"eventkit: {len(failed)} of {len(results)} recordings failed", file=sys.stderr)
    return 1 if failed else 0


def _cmd_dataset_eval(args) -> int:
    from datasets.evaluate import evaluate

    tables = evaluate(args.folder, args.detectors or [None], stage=args.stage,
                      closed_loop=args.closed_loop, executor=args.executor,
                      workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    import pandas as pd

    table = pd.concat(list(tables.values()), ignore_index=True)
    if len(tables) == 1 and not args.markdown:
        _print_table(table)
    else:
        from pipelines.leaderboard import render

        print(render(tables, markdown=args.markdown))
    _write_metrics(table, args.metrics)
    return _report_failures(table)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to document the CLI)."""
    parser = _Parser(prog="eventkit", description="Event-camera recordings, a spiking Hough "
                     "network and pole tracking for a snake robot with a DVS.")
    parser.add_argument("--version", action="version", version=f"eventkit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add in (_add_convert, _add_info, _add_replay, _add_sweep, _add_record, _add_dataset,
                _add_figures, _add_view, _add_bench):
        add(sub)
    return parser


EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE
"""Exit status when stdout's reader went away (``eventkit info x | head -1``), as the
Unix tools that die of SIGPIPE."""


def _sigterm_as_ctrl_c() -> Callable[[], object]:
    """Make SIGTERM stop the command as Ctrl-C does; returns what undoes it.

    Both signals also set :data:`eventkit.io.publish.interrupt`, which writers check before a
    file gets its final name: Python ignores the ``KeyboardInterrupt`` of a signal that
    arrives while a finaliser or weakref callback runs."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None  # only the main thread may set handlers
    from eventkit.io.publish import interrupt

    pid = os.getpid()

    def handler(signum, frame):
        if os.getpid() != pid:  # a forked worker: as without this handler
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        interrupt.pending = True
        raise KeyboardInterrupt

    def unraisable(info):  # the swallowed stop is the flag's now: no traceback for it
        if not (interrupt.pending and issubclass(info.exc_type, KeyboardInterrupt)):
            hook(info)

    interrupt.pending = False
    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    hook, sys.unraisablehook = sys.unraisablehook, unraisable

    def restore():
        sys.unraisablehook = hook
        for sig, old in previous.items():
            signal.signal(sig, signal.SIG_DFL if old is None else old)

    return restore


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status.

    SIGTERM stops a command as Ctrl-C does (exit 130, outputs kept or removed as on
    Ctrl-C): writers then leave no half-written file behind.
    """
    if hasattr(sys.stdout, "reconfigure"):  # a file name that is not UTF-8 never crashes
        sys.stdout.reconfigure(errors="backslashreplace")
    args = build_parser().parse_args(argv)
    restore = _sigterm_as_ctrl_c()
    if hasattr(signal, "SIGXFSZ"):  # past a file size limit, writes then fail (EFBIG)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        status = args.func(args)
        sys.stdout.flush()  # here, where a broken pipe is handled, not at exit
        from eventkit.io.publish import interrupt

        interrupt.check()  # a stop whose KeyboardInterrupt Python swallowed
        return status
    except EventkitError as e:
        _fail(str(e))
    except BrokenPipeError:
        # Python's recipe: point stdout at /dev/null so the flush at exit is silent.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except OSError as e:  # full disk, missing or unreadable file, ...
        name = os.fsdecode(e.filename) if isinstance(e.filename, bytes) else e.filename
        _fail(f"{name}: {os_error_text(e)}" if name else os_error_text(e))
    except KeyboardInterrupt:
        print("eventkit: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        restore()
    return 0


if __name__ == "__main__":
    sys.exit(main())
