"""Shared fixtures: where the real recordings live, and a CLI runner."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("EVENTKIT_TEST_DATA")
                   or os.environ.get("EVENTKIT_SHARED_DATA")
                   or ROOT.parent / "shared" / "data")
"""The real recordings: ``$EVENTKIT_TEST_DATA`` (older name ``$EVENTKIT_SHARED_DATA``),
by default ``../shared/data`` beside the checkout."""


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real recordings. Without it the tests that need it skip, with the
    reason, unless ``EVENTKIT_REQUIRE_DATA=1`` (as CI sets), where they fail."""
    if not SHARED_DATA.is_dir():
        why = f"real recordings not found at {SHARED_DATA}; set EVENTKIT_TEST_DATA"
        if os.environ.get("EVENTKIT_REQUIRE_DATA") == "1":
            pytest.fail(why)
        pytest.skip(why)
    return SHARED_DATA


@pytest.fixture
def run_cli(capsys):
    """Run ``eventkit ARGS`` in-process: ``run_cli(*args) -> (status, stdout, stderr)``.

    A usage error's ``SystemExit`` becomes its status, and each call returns only what that
    call printed (``capsys`` is read and reset), so a test can run several commands.
    """
    from eventkit.cli import main

    def run(*args) -> tuple[int, str, str]:
        try:
            status = main([str(a) for a in args])
        except SystemExit as e:
            status = e.code
        out, err = capsys.readouterr()
        return status, out, err

    return run


@pytest.fixture(scope="session")
def short_recording(tmp_path_factory) -> Path:
    """A 4 s closed-loop recording of paper case 2 (seed 0), made once per test session."""
    from recorders.loop import RecordConfig, record

    path = tmp_path_factory.mktemp("short") / "paper-case2-4s.h5"
    record(RecordConfig(scene="paper-case2", duration_s=4.0), path, progress=False)
    return path


@pytest.fixture(scope="session")
def short_replay(short_recording, tmp_path_factory) -> Path:
    """``eventkit replay --stage control`` of :func:`short_recording`."""
    from pipelines.replay import replay_file

    out = tmp_path_factory.mktemp("short_replay") / "paper-case2-4s.replay.h5"
    return replay_file(short_recording, stage="control", out=out).output


@pytest.fixture(scope="session")
def paper_runs(tmp_path_factory) -> dict:
    """Both paper cases recorded closed loop (seed 0, 120 s limit): ``{scene: (path, result)}``.

    Built through the ``paper`` dataset suite, as ``eventkit dataset build paper`` does; about
    40 s of wall time each on the 2-core VM.
    """
    from tests.fingerprint import record_paper

    return record_paper(tmp_path_factory.mktemp("paper"))
