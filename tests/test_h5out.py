"""Writing under a temporary name: nothing half-written ever carries the final name."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from hdf5plugin import Blosc

from eventkit.io.h5out import H5Output
from eventkit.io.publish import partial_path, written_atomically


def test_a_failed_write_leaves_neither_the_file_nor_its_temporary_name(tmp_path):
    out = tmp_path / "table.json"
    out.write_text("old")
    with pytest.raises(RuntimeError, match="disk full"), written_atomically(out) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert out.read_text() == "old"  # the previous file is untouched
    assert not partial_path(out).exists()


def test_a_finished_write_replaces_the_file_and_removes_the_temporary_one(tmp_path):
    out = tmp_path / "table.json"
    out.write_text("old")
    with written_atomically(out) as tmp:
        assert tmp == tmp_path / "table.json.partial" and out.read_text() == "old"
        tmp.write_text("new")
    assert out.read_text() == "new" and sorted(tmp_path.iterdir()) == [out]


# --- appends: written in whole chunks, stored exactly ---------------------------------------

def _appended_and_flushed(path, rng, chunk_rows):
    """Random appends (1-D and 2-D, copied and handed over) with flushes in between; what
    was appended, per dataset."""
    out = H5Output(path, chunk_rows=chunk_rows)
    sent: dict[str, list[np.ndarray]] = {"a": [], "g/c": [], "m": []}
    for _ in range(int(rng.integers(1, 25))):
        k = int(rng.integers(0, 3 * chunk_rows))
        a = rng.integers(0, 1 << 40, k)
        out.append("a", a)
        sent["a"].append(a.copy())
        a[:] = -1  # the caller reuses its array: what was appended is a copy
        c = rng.random(k).astype("f4")
        out.append_columns("g", {"c": c})
        sent["g/c"].append(c)
        m = rng.integers(0, 9, (k, 3)).astype("i2")
        out.append("m", m, copy=False)
        sent["m"].append(m)
        if rng.random() < 0.4:
            out.flush()
    return out.close(), sent


@pytest.mark.parametrize("chunk_rows", [1, 7, 64, 1000])
def test_appends_in_any_pieces_with_flushes_between_are_stored_exactly(tmp_path, chunk_rows):
    rng = np.random.default_rng(chunk_rows)
    for trial in range(8):
        path, sent = _appended_and_flushed(tmp_path / f"o{trial}.h5", rng, chunk_rows)
        with h5py.File(path) as f:
            for name, parts in sent.items():
                np.testing.assert_array_equal(f[name][()], np.concatenate(parts))


def test_every_write_covers_whole_chunks_or_ends_at_the_last_row(tmp_path, monkeypatch):
    # A chunk written in part is read back, decompressed and compressed again by the next
    # write into it; appends never do that, however they are cut and flushed.
    import eventkit.io.h5out as h5out

    writes = []
    write_rows = h5out._write_rows

    def spy(ds, start, values):
        writes.append((ds.name, start, start + len(values), ds.chunks[0], ds.shape[0]))
        write_rows(ds, start, values)

    monkeypatch.setattr(h5out, "_write_rows", spy)
    out = H5Output(tmp_path / "o.h5", chunk_rows=100)
    rng = np.random.default_rng(0)
    total = 0
    for _ in range(40):
        k = int(rng.integers(1, 250))
        out.append("a", np.arange(total, total + k))
        total += k
        if rng.random() < 0.3:
            out.flush()
    path = out.close()
    assert writes
    for _name, start, stop, rows, length in writes:
        assert start % rows == 0 and (stop % rows == 0 or stop == length)
    with h5py.File(path) as f:
        np.testing.assert_array_equal(f["a"][()], np.arange(total))


def test_blosc_shuffles_bytes_of_wide_values_and_bits_of_one_byte_values(tmp_path):
    out = H5Output(tmp_path / "o.h5")
    for name, dtype in (("t", "<i8"), ("x", "<u2"), ("p", "u1"), ("b", "?")):
        out.create(name, dtype)
    path = out.close()
    with h5py.File(path) as f:
        for name, shuffle in (("t", Blosc.SHUFFLE), ("x", Blosc.SHUFFLE),
                              ("p", Blosc.BITSHUFFLE), ("b", Blosc.BITSHUFFLE)):
            code, _, values, _ = f[name].id.get_create_plist().get_filter(0)
            # Blosc's options: 4 reserved, level, shuffle, codec
            assert code == 32001 and values[4:7] == (5, shuffle, 0), name  # BloscLZ, 5


def test_an_early_flush_writes_whole_chunks_and_the_next_flush_the_rest(tmp_path, monkeypatch):
    import eventkit.io.h5out as h5out

    monkeypatch.setattr(h5out, "MAX_BUFFER_BYTES", 4000)  # 500 int64 rows
    out = H5Output(tmp_path / "o.h5", chunk_rows=64, flush_interval_s=3600)
    sent = np.arange(10_000)
    done = 0
    for k in (300, 450, 1, 700, 333, 2000):
        out.append("a", sent[done:done + k])
        done += k
        if not out.tmp_path.exists():  # shown at the first flush
            assert done * 8 < 4000
            continue
        with h5py.File(out.tmp_path, "r", locking=False) as f:
            # on disk: a prefix of what was appended, in whole chunks
            stored = f["a"][()]
            assert len(stored) % 64 == 0 and len(stored) > done - 64 - 500
            np.testing.assert_array_equal(stored, sent[:len(stored)])
    out.flush()  # a flush writes everything, the last chunk as far as it goes
    with h5py.File(out.tmp_path, "r", locking=False) as f:
        np.testing.assert_array_equal(f["a"][()], sent[:done])
    out.close()
