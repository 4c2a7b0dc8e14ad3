"""What writers leave behind when things go wrong: kills, full disks, a second writer, bad
arguments (docs/format.md, "What a kill or a full disk leaves"; docs/cli.md).

The CLI's promise: bad input is one line ``eventkit: error: ...`` on stderr and exit 2, and
no command leaves a half-written file under its final name.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eventkit.config import apply_overrides
from eventkit.errors import ConfigError, OutputBusyError, OutputExistsError
from eventkit.events import make_events
from eventkit.io.h5out import H5Output
from eventkit.io.publish import partial_path
from eventkit.io.recording import Recording, RecordingWriter

ENV = dict(os.environ, MUJOCO_GL="egl", PYTHONUNBUFFERED="1")


# --- helpers --------------------------------------------------------------------------------
def _events(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return make_events(np.arange(n) * 10, rng.integers(0, 128, n), rng.integers(0, 128, n),
                       rng.integers(0, 2, n))


def _npy(path: Path, n: int = 200_000) -> Path:
    np.save(path, _events(n))
    return path


def _recording(path: Path, n: int = 20_000) -> Path:
    with RecordingWriter(path, width=128, height=128, source="test", t_offset=0) as w:
        w.append(_events(n))
    return path


def _cli(*args, limit_bytes: int | None = None, **kw) -> subprocess.CompletedProcess:
    """``eventkit ARGS`` in a fresh process, optionally under a file size limit (a full
    disk as far as the process can tell: writes past it fail with EFBIG)."""
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run([sys.executable, "-m", "eventkit", *map(str, args)],
                          capture_output=True, text=True, env=ENV, timeout=300,
                          preexec_fn=limit if limit_bytes is not None else None, **kw)


def _assert_one_line_error(rc: int, stderr: str, *needles: str) -> None:
    lines = stderr.strip().splitlines()
    assert rc == 2, stderr
    assert len(lines) == 1 and lines[0].startswith("eventkit: error: "), stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"{path} never appeared: {proc.communicate()}")
        time.sleep(0.001)


# --- 1. a second writer ---------------------------------------------------------------------
def test_a_second_writer_is_refused_even_with_force_and_the_first_finishes(tmp_path):
    out = tmp_path / "same.h5"
    first = RecordingWriter(out, width=128, height=128, source="test", t_offset=0)
    with pytest.raises(OutputBusyError, match="another eventkit process is writing"):
        RecordingWriter(out, width=128, height=128, source="test", t_offset=0, force=True)
    first.append(_events(1000))
    first.close()
    with Recording(out) as rec:
        assert len(rec) == 1000 and rec.complete
    assert _listing(tmp_path) == ["same.h5"]  # the refused writer left nothing either


def test_the_cli_refuses_a_second_writer_in_one_line(tmp_path, run_cli):
    src, out = _npy(tmp_path / "big.npy", 1000), tmp_path / "same.h5"
    first = RecordingWriter(out, width=128, height=128, source="test", t_offset=0)
    rc, _, err = run_cli("convert", src, out, "--width", 128, "--height", 128,
                       "--force")
    _assert_one_line_error(rc, err, "same.h5.partial", "another eventkit process")
    first.append(_events(500))
    first.close()
    rc, out_text, _ = run_cli("info", out, "--json")
    assert rc == 0 and json.loads(out_text)["events"] == 500


def _killed_writer(out: Path) -> None:
    """A writer that dies (os._exit, as SIGKILL) after a flush: its .partial stays."""
    subprocess.run([sys.executable, "-c", textwrap.dedent(f"""
        import os, numpy as np
        from eventkit.events import make_events
        from eventkit.io.recording import RecordingWriter
        w = RecordingWriter({str(out)!r}, width=128, height=128, source="test", t_offset=0)
        w.append(make_events(np.arange(100), np.zeros(100), np.zeros(100), np.ones(100)))
        w.out.flush()
        os._exit(0)
    """)], check=True, env=ENV)


def test_a_partial_left_by_a_killed_writer_is_kept_unless_force(tmp_path, run_cli):
    src, out = _npy(tmp_path / "in.npy", 1000), tmp_path / "out.h5"
    _killed_writer(out)
    left = partial_path(out)
    with Recording(left) as rec:
        assert len(rec) == 100 and not rec.complete
    rc, _, err = run_cli("convert", src, out, "--width", 128, "--height", 128)
    _assert_one_line_error(rc, err, "killed", "--force")
    assert left.exists()
    rc, _, err = run_cli("convert", src, out, "--width", 128, "--height", 128,
                       "--force")
    assert rc == 0, err
    assert _listing(tmp_path) == ["in.npy", "out.h5"]
    other = tmp_path / "other.h5"
    _killed_writer(other)
    with pytest.raises(OutputExistsError, match="killed"):  # the library says the same
        H5Output(other).publish()
    assert _listing(tmp_path) == ["in.npy", "other.h5.partial", "out.h5"]


# --- 2. an output that is the input ---------------------------------------------------------
@pytest.mark.parametrize("shape", ["partial", "same", "symlink", "hardlink", "out-symlink",
                                   "dot-slash"])
def test_an_output_that_is_the_input_is_refused_and_the_input_kept(tmp_path, run_cli,
                                                                   monkeypatch, shape):
    monkeypatch.chdir(tmp_path)
    rec = _recording(tmp_path / "run.h5")
    if shape == "partial":  # convert run.h5.partial run.h5
        src, out = tmp_path / "run.h5.partial", tmp_path / "run.h5"
        os.replace(rec, src)
    elif shape == "same":
        src, out = rec, rec
    elif shape == "symlink":
        src, out = tmp_path / "link.h5", rec
        src.symlink_to(rec)
    elif shape == "hardlink":
        src, out = tmp_path / "hard.h5", rec
        os.link(rec, src)
    elif shape == "out-symlink":
        src, out = rec, tmp_path / "link.h5"
        out.symlink_to(rec)
    else:
        src, out = Path("run.h5"), Path("./run.h5")
    before, digest = _listing(tmp_path), _digest(src)
    rc, _, err = run_cli("convert", src, out, "--force")
    _assert_one_line_error(rc, err, "would destroy the input")
    assert _listing(tmp_path) == before and _digest(src) == digest


# --- 3. batch replay of inputs that share a name --------------------------------------------
def test_replay_refuses_inputs_that_would_write_the_same_output(tmp_path, run_cli):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        _recording(tmp_path / folder / "x.h5")
    out = tmp_path / "o"
    rc, _, err = run_cli("replay", tmp_path / "a/x.h5", tmp_path / "b/x.h5",
                       "--out", out)
    _assert_one_line_error(rc, err, "a/x.h5", "b/x.h5", "x.replay.h5")
    assert not out.exists()
    rc, _, err = run_cli("replay", tmp_path / "a/x.h5", tmp_path / "a/x.h5")
    _assert_one_line_error(rc, err, "both be replayed into")
    # x.replay.h5 is the output of x.h5 and an input too: one would destroy the other
    shutil.copy(tmp_path / "a/x.h5", tmp_path / "a/x.replay.h5")
    rc, _, err = run_cli("replay", tmp_path / "a/x.h5", tmp_path / "a/x.replay.h5")
    _assert_one_line_error(rc, err, "is also the replay output")
    rc, _, err = run_cli("replay", tmp_path / "a/x.h5", "--out", tmp_path / "a/x.h5",
                       "--force")
    _assert_one_line_error(rc, err, "would destroy the input")
    assert _listing(tmp_path / "a") == ["x.h5", "x.replay.h5"]


# --- 4. killed or terminated in the first second --------------------------------------------
_SLOW_WRITER = textwrap.dedent("""
    import sys, time, numpy as np
    from eventkit.events import make_events
    from eventkit.io.recording import RecordingWriter
    w = RecordingWriter(sys.argv[1], width=128, height=128, source="test",
                        flush_interval_s=0.02)
    t = 0
    while True:
        n = 3000
        w.append(make_events(t + np.arange(n), np.arange(n) % 128, np.arange(n) % 97,
                             np.arange(n) % 2))
        w.append_group("robot", t=np.array([t]), head_angle=np.array([0.1]))
        t += n
        time.sleep(0.002)
""")


@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(delay_s=st.one_of(st.just(0.0), st.floats(0.0, 0.4)))
def test_a_partial_is_readable_from_the_moment_it_appears(tmp_path, delay_s):
    out = Path(tempfile.mkdtemp(dir=tmp_path)) / "k.h5"
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, str(out)], env=ENV)
    _wait_for(partial_path(out), proc)
    time.sleep(delay_s)
    proc.kill()
    proc.wait(timeout=30)
    # (a kill in the instant between linking the file and removing its hidden name can
    # leave that hidden name too; docs/format.md)
    assert [n for n in _listing(out.parent) if not n.startswith(".")] == ["k.h5.partial"]
    with Recording(partial_path(out)) as rec:
        assert not rec.complete
        t = rec.events()["t"]
        assert np.all(np.diff(t) >= 0) and len(t) == len(rec)
        assert rec.time_window(0, 10**12)["t"].tolist() == t.tolist()


def _signal_after_partial(cmd: list, out: Path, sig: int, delay_s: float):
    proc = subprocess.Popen([sys.executable, "-m", "eventkit", *map(str, cmd)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ENV)
    _wait_for(partial_path(out), proc)
    time.sleep(delay_s)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    return proc.returncode, stdout, stderr


def test_record_killed_in_its_first_second_leaves_a_readable_partial(tmp_path):
    out = tmp_path / "k.h5"
    rc, _, _ = _signal_after_partial(["record", "--duration", 8, "--out", out], out,
                                     signal.SIGKILL, 0.2)
    assert rc == -signal.SIGKILL and not out.exists()
    info = _cli("info", partial_path(out), "--json")
    assert info.returncode == 0, info.stderr
    assert json.loads(info.stdout)["complete"] is False


@pytest.mark.parametrize("delay_s", [0.0, 0.3])
def test_sigterm_in_the_first_second_of_record_is_ctrl_c(tmp_path, delay_s):
    out = tmp_path / "k.h5"
    rc, _, stderr = _signal_after_partial(["record", "--duration", 8, "--out", out], out,
                                          signal.SIGTERM, delay_s)
    assert rc == 130, stderr
    assert "Traceback" not in stderr and not partial_path(out).exists()
    if out.exists():  # interrupted once the run started: kept, as Ctrl-C keeps it
        with Recording(out) as rec:
            assert not rec.complete
    assert set(_listing(tmp_path)) <= {"k.h5"}


def test_sigterm_during_convert_is_ctrl_c_and_leaves_nothing(tmp_path):
    src, out = _npy(tmp_path / "big.npy", 6_000_000), tmp_path / "k.h5"
    rc, _, stderr = _signal_after_partial(
        ["convert", src, out, "--width", 128, "--height", 128, "--compression", "gzip",
         "--sort"], out, signal.SIGTERM, 0.0)
    assert rc == 130 and stderr.strip() == "eventkit: interrupted", stderr
    assert _listing(tmp_path) == ["big.npy"]


def test_a_stop_that_python_swallowed_still_stops_and_leaves_nothing(tmp_path, run_cli,
                                                                    monkeypatch):
    """A signal that arrives while a weakref callback runs raises a KeyboardInterrupt that
    Python ignores (seen once in CI: ``convert`` then completed and exited 0). The handler's
    flag is checked before the output gets its name: simulated here by setting it, without
    raising, while the file is being closed."""
    import eventkit.io.compact as compact
    from eventkit.io.publish import interrupt

    src, out = _npy(tmp_path / "in.npy", 20_000), tmp_path / "o.h5"
    real = compact.compacted

    def swallowed(tmp, path):
        interrupt.pending = True  # what the handler did before its exception was lost
        return real(tmp, path)

    monkeypatch.setattr(compact, "compacted", swallowed)
    rc, _, err = run_cli("convert", src, out, "--width", 128, "--height", 128)
    assert rc == 130 and err.strip() == "eventkit: interrupted", err
    assert _listing(tmp_path) == ["in.npy"]
    monkeypatch.setattr(compact, "compacted", real)
    assert run_cli("convert", src, out, "--width", 128, "--height", 128)[0] == 0  # reset


# --- 5. a full disk -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def npy_200k(tmp_path_factory) -> Path:
    return _npy(tmp_path_factory.mktemp("npy") / "in.npy")


@settings(max_examples=6, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(limit_kib=st.one_of(st.just(1), st.integers(2, 1024)),
       compression=st.sampled_from(["none", "gzip", "blosc-lz4"]))
def test_convert_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, npy_200k, limit_kib,
                                                               compression):
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    proc = _cli("convert", npy_200k, folder / "fs.h5", "--width", 128, "--height", 128,
                "--compression", compression, limit_bytes=limit_kib * 1024)
    if compression != "none" and proc.returncode == 0:
        return  # compressed small enough to fit: nothing to check
    _assert_one_line_error(proc.returncode, proc.stderr, "fs.h5", "File too large")
    assert _listing(folder) == []


@pytest.mark.parametrize("limit_kib", [4, 64])
def test_record_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, limit_kib):
    proc = _cli("record", "--duration", 1, "--out", tmp_path / "fs.h5",
                limit_bytes=limit_kib * 1024)
    _assert_one_line_error(proc.returncode, proc.stderr, "fs.h5", "File too large")
    assert _listing(tmp_path) == []


def test_replay_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    rec = _recording(tmp_path / "run.h5", 200_000)
    proc = _cli("replay", rec, "--out", tmp_path / "out", limit_bytes=8 * 1024)
    _assert_one_line_error(proc.returncode, proc.stderr, "run.replay.h5", "File too large")
    assert _listing(tmp_path / "out") == []


# --- 6. record errors after the writer exists -----------------------------------------------
def test_record_validates_its_settings_before_the_output_exists(tmp_path, run_cli):
    rc, _, err = run_cli("record", "--duration", 1, "--out", tmp_path / "r.h5",
                       "--set", "record.max_frame_us=-5")
    _assert_one_line_error(rc, err, "record.max_frame_us=-5", "> 0")
    assert _listing(tmp_path) == []


@pytest.mark.parametrize("failure", [RuntimeError("boom"), KeyboardInterrupt()])
def test_any_record_error_after_the_writer_exists_removes_the_partial(tmp_path, monkeypatch,
                                                                      failure):
    import recorders.loop as loop

    def fail(*args, **kwargs):
        raise failure

    monkeypatch.setattr(loop, "_write_static", fail)  # before the run: nothing worth keeping
    with pytest.raises(type(failure)):
        loop.record(loop.RecordConfig(duration_s=0.1), tmp_path / "r.h5", progress=False)
    assert _listing(tmp_path) == []


# --- 10. bad arguments ----------------------------------------------------------------------
BAD_RECORD_ARGS = {
    "snake-json": (["--set", "sim.snake={bad"], "not valid JSON"),
    "cpg-number": (["--set", "sim.cpg=5"], "JSON object of CPGConfig"),
    "cpg-unknown": (["--set", 'sim.cpg={"nope": 1}'], "no parameter 'nope'"),
    "duration-inf": (["--duration", "inf"], "--duration inf"),
    "duration-nan": (["--duration", "nan"], "--duration nan"),
    "seed-negative": (["--seed", "-1"], "--seed -1"),
}


@pytest.mark.parametrize("case", sorted(BAD_RECORD_ARGS))
def test_bad_record_arguments_are_one_line_and_leave_nothing(tmp_path, run_cli, case):
    args, needle = BAD_RECORD_ARGS[case]
    rc, _, err = run_cli("record", "--out", tmp_path / "r.h5", "--duration", 1, *args)
    _assert_one_line_error(rc, err, needle)
    assert _listing(tmp_path) == []


@pytest.mark.parametrize("address", ["not a url", "foo://x:1"])
def test_a_malformed_scheduler_address_is_one_line(tmp_path, run_cli, address):
    rec = _recording(tmp_path / "run.h5", 100)
    rc, _, err = run_cli("replay", rec, "--out", tmp_path / "o", "--executor", "dask",
                       "--scheduler", address)
    _assert_one_line_error(rc, err, f"--scheduler {address}", "tcp://HOST")
    assert _listing(tmp_path) == ["run.h5"]


def _record_keys() -> list[str]:
    import dataclasses

    from recorders.loop import RecordConfig, resolve_configs

    configs = resolve_configs(RecordConfig())
    return [f"{section}.{f.name}" for section, config in configs.items()
            if dataclasses.is_dataclass(config) for f in dataclasses.fields(config)]


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_any_set_value_is_applied_or_refused_as_a_config_error(data):
    from recorders.loop import RecordConfig, resolve_configs

    key = data.draw(st.sampled_from(_record_keys()))
    value = data.draw(st.one_of(
        st.text(max_size=12), st.sampled_from(["inf", "-inf", "nan", "-1", "0", "1e400",
                                               "{", "[]", "{}", "null", '{"x": 1}', "5",
                                               "true", '"a"', "[1, 2]"])))
    try:
        apply_overrides(resolve_configs(RecordConfig()), [f"{key}={value}"])
    except ConfigError:
        pass


# --- 11. a file name that is not UTF-8 ------------------------------------------------------
def test_a_batch_with_a_file_name_that_is_not_utf8_replays_and_prints_it(tmp_path):
    good = _recording(tmp_path / "good.h5", 2000)
    odd = Path(os.fsdecode(os.fsencode(tmp_path) + b"/\xff.h5"))
    shutil.copy(good, odd)
    proc = _cli("replay", good, odd, "--out", tmp_path / "o", "--metrics", tmp_path / "m.csv")
    assert proc.returncode == 0, proc.stderr
    assert "\\xff.h5" in proc.stdout and "Traceback" not in proc.stderr
    assert os.listdir(os.fsencode(tmp_path / "o")) in ([b"good.replay.h5", b"\xff.replay.h5"],
                                                       [b"\xff.replay.h5", b"good.replay.h5"])
    assert "\\xff.h5" in (tmp_path / "m.csv").read_text()


# --- 13. bench and pipes --------------------------------------------------------------------
@pytest.mark.parametrize("events", ["-5", "0", "many"])
def test_bench_refuses_a_count_that_is_not_positive(run_cli, events):
    rc, _, err = run_cli("bench", "io", "--events", events)
    _assert_one_line_error(rc, err, "--events")


def test_bench_save_into_a_folder_fails_before_the_run(tmp_path, run_cli, monkeypatch):
    import eventkit.benchmarks

    def never(*args, **kwargs):
        raise AssertionError("the benchmark ran before --save was checked")

    monkeypatch.setattr(eventkit.benchmarks, "run_benchmarks", never)
    (tmp_path / "rows.json").mkdir()
    rc, _, err = run_cli("bench", "io", "--events", 1000, "--save",
                       tmp_path / "rows.json")
    _assert_one_line_error(rc, err, "--save", "is a directory")


def test_a_closed_pipe_ends_info_quietly(tmp_path):
    rec = _recording(tmp_path / "run.h5", 100)
    proc = subprocess.Popen([sys.executable, "-m", "eventkit", "info", str(rec)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    proc.stdout.close()  # as `| head -1` does, here before anything is written
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 128 + signal.SIGPIPE
    assert stderr == ""


def test_files_written_atomically_get_the_usual_permissions(tmp_path):
    """A file made through the exclusive claim is rw for the user as any new file is (0o666
    less the umask), not executable."""
    from eventkit.io.publish import written_atomically

    out = tmp_path / "x.json"
    with written_atomically(out) as tmp:
        tmp.write_text("[]")
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask
