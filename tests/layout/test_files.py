"""The one atomic writer: all or nothing, umask permissions, unique temporary names."""

import json
import os
import threading

import numpy as np
import pytest
from matplotlib.figure import Figure

from factorgraph_ai.files import atomic_path, save_figure, write_json, write_text


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "report.md"
    write_text(target, "old\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]


def test_files_get_the_umask_permissions_not_0600(tmp_path):
    old = os.umask(0o022)
    try:
        path = write_json(tmp_path / "a.json", {"x": 1})
    finally:
        os.umask(old)
    assert oct(path.stat().st_mode & 0o777) == oct(0o644)
    assert json.loads(path.read_text()) == {"x": 1}


def test_every_format_goes_through_it(tmp_path):
    fig = Figure()
    fig.add_subplot(1, 1, 1).plot([0, 1])
    for suffix in (".png", ".svg"):
        assert save_figure(fig, tmp_path / f"f{suffix}").stat().st_size > 0
    with atomic_path(tmp_path / "a.npz") as tmp, open(tmp, "wb") as handle:
        np.savez(handle, x=np.arange(3))
    np.testing.assert_array_equal(np.load(tmp_path / "a.npz")["x"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "f.png", "f.svg"]


def test_concurrent_writers_never_share_a_temporary_name(tmp_path):
    target = tmp_path / "table1.json"
    errors = []

    def writer(k):
        try:
            for _ in range(20):
                write_json(target, {"writer": k, "payload": list(range(200))})
        except Exception as exc:  # noqa: BLE001 - any failure is the finding
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert json.loads(target.read_text())["payload"] == list(range(200))  # one whole file, never a mix
    assert [p.name for p in tmp_path.iterdir()] == ["table1.json"]


def test_a_writer_that_writes_nothing_is_an_error(tmp_path):
    with pytest.raises(OSError, match="nothing was written"):
        with atomic_path(tmp_path / "x.gif"):
            pass
    assert not (tmp_path / "x.gif").exists()
