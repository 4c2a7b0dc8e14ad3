"""``eventkit dataset build`` on every executor: the same recordings, dataset for dataset."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from datasets.suites import build_suite
from tests.fingerprint import datasets

pytestmark = pytest.mark.slow

SUITE = "random:0-1:2"
"""Two random scenes of 2 s: enough to see that the executor changes nothing."""


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    results = build_suite(SUITE, out, log=lambda _: None, progress=False)
    assert [r.ok for r in results] == [True, True]
    return out


def _same_files(a, b):
    names = sorted(p.name for p in a.glob("*.h5"))
    assert names == ["random-000.h5", "random-001.h5"]
    assert names == sorted(p.name for p in b.glob("*.h5"))
    for name in names:
        assert datasets(a / name) == datasets(b / name), name


def test_two_process_workers_build_what_the_serial_build_does(serial, tmp_path):
    results = build_suite(SUITE, tmp_path, executor="processes", workers=2,
                          log=lambda _: None, progress=False)
    assert [r.ok for r in results] == [True, True]
    _same_files(serial, tmp_path)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_dask_scheduler_and_two_workers_build_the_same_suite(serial, tmp_path):
    dask = os.path.join(os.path.dirname(sys.executable), "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        time.sleep(3)
        procs += [subprocess.Popen([dask, "worker", address, "--nthreads", "1",
                                    "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL) for _ in range(2)]
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        results = build_suite(SUITE, tmp_path, executor="dask", scheduler=address,
                              log=lambda _: None, progress=False)
        assert [r.ok for r in results] == [True, True], [r.error for r in results]
        _same_files(serial, tmp_path)
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


def test_a_bad_set_is_one_line_before_anything_is_recorded(tmp_path, run_cli):
    status, out, err = run_cli("dataset", "build", "random:0-0:2", "--out", tmp_path,
                               "--set", "sim.no_such_field=1")
    assert status == 2 and err.count("\n") == 1
    assert err.startswith("eventkit: error: ") and "no_such_field" in err
    assert list(tmp_path.glob("*.h5")) == []
