"""Writing under a temporary name: nothing half-written ever carries the final name."""

from __future__ import annotations

import pytest

from eventkit.h5out import partial_path, written_atomically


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
