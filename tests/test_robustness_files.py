"""Result files are written safely (issue 13, item 7): unique temporary names in the
target's folder, nothing left behind on failure, symbolic links written through, special
files refused or written directly, and the file named in every error."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from cedecouple.cli.main import main
from cedecouple.errors import OutputFileError
from cedecouple.files import atomic_write, open_output
from cedecouple.simulate.result import Result

from test_robustness_inputs import BASE


def leftovers(folder, keep):
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def test_a_failed_write_keeps_the_earlier_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("earlier", encoding="utf-8")
    with pytest.raises(ZeroDivisionError):
        with atomic_write(target) as fh:
            fh.write("half")
            1 / 0
    assert target.read_text(encoding="utf-8") == "earlier"
    assert leftovers(tmp_path, {"out.json"}) == []


def test_two_writers_of_the_same_file_do_not_collide(tmp_path):
    """Each writer has its own temporary: the file is one writer's whole content."""
    target = tmp_path / "out.txt"
    start = threading.Barrier(2)
    errors = []

    def write(tag):
        try:
            with atomic_write(target) as fh:
                start.wait(timeout=10)  # both temporaries open at the same time
                for _ in range(2000):
                    fh.write(tag * 10 + "\n")
        except Exception as err:  # noqa: BLE001 - reported below
            errors.append(err)

    threads = [threading.Thread(target=write, args=(t,)) for t in "ab"]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    lines = set(target.read_text(encoding="utf-8").splitlines())
    assert lines in ({"a" * 10}, {"b" * 10})
    assert leftovers(tmp_path, {"out.txt"}) == []


def test_a_symbolic_link_is_written_through(tmp_path):
    real = tmp_path / "data" / "run.csv"
    real.parent.mkdir()
    real.write_text("old", encoding="utf-8")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    Result(np.array([0.0, 1.0]), {"x": np.array([1.0, 2.0])}).to_csv(link)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert Result.from_csv(real)["x"].tolist() == [1.0, 2.0]


def test_a_fifo_or_a_directory_is_refused_and_dev_null_written(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for bad, kind in ((fifo, "a FIFO"), (tmp_path, "a directory")):
        with pytest.raises(OutputFileError, match=f"^{bad}: is {kind}, not a regular file"):
            with atomic_write(bad) as fh:
                fh.write("x")
    assert fifo.exists() and not fifo.is_file()  # not replaced by a regular file
    with atomic_write("/dev/null") as fh:
        fh.write("discarded")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_error_names_the_file():
    with pytest.raises(OutputFileError, match="^/dev/full: cannot write: No space left on device"):
        with atomic_write("/dev/full") as fh:
            fh.write("x" * 100000)
    fh = open_output("/dev/full")
    with pytest.raises(OutputFileError, match="^/dev/full: cannot write"):
        fh.write("x" * 100000)
        fh.flush()


def test_a_missing_folder_is_named(tmp_path):
    with pytest.raises(OutputFileError, match="does not exist"):
        with atomic_write(tmp_path / "no" / "out.csv") as fh:
            fh.write("x")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_the_command_line_names_the_file_it_cannot_write(tmp_path, capsys):
    model = tmp_path / "m.yaml"
    model.write_text(BASE, encoding="utf-8")
    assert main(["simulate", str(model), "-q", "--t-end", "0.1", "--json", "/dev/full"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("cedecouple: error: /dev/full: cannot write: No space left on device")


def test_the_writers_leave_no_temporary_files(tmp_path, capsys):
    model = tmp_path / "m.yaml"
    model.write_text(BASE, encoding="utf-8")
    out = tmp_path / "out"
    out.mkdir()
    assert main(["simulate", str(model), "-q", "--t-end", "0.1", "--json", str(out / "r.json"),
                 "--csv", str(out / "r.csv"), "--plot", str(out / "r.png")]) == 0
    assert main(["sweep", str(model), "--param", "k=100:200:2", "--out", str(out / "s.csv"),
                 "--plot", str(out / "s.png"), "--t-end", "0.1", "--no-progress"]) == 0
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    assert {"r.json", "r.csv", "r.png", "s.csv", "s.png"} <= {p.name for p in out.iterdir()}


def test_the_record_of_written_files_is_bounded(tmp_path, monkeypatch):
    """A notebook's thousands of sweeps each complete their CSV's sidecar: the record
    written() keeps the newest MAX_WRITTEN, and written(since) those after a mark (what
    the command line lists after an interrupt) however many came before."""
    import collections
    from cedecouple import files
    monkeypatch.setattr(files, "_written", collections.deque(maxlen=files.MAX_WRITTEN))
    monkeypatch.setattr(files, "_n_written", 0)
    a, b = tmp_path / "a.csv", tmp_path / "a.csv-metadata.json"
    for _ in range(files.MAX_WRITTEN):
        for p in (a, b):
            with files.atomic_write(p) as f:
                f.write("x")
    assert len(files.written()) <= files.MAX_WRITTEN
    mark = files.written_count()
    assert files.written(mark) == []
    for p in (a, b):
        with files.atomic_write(p) as f:
            f.write("y")
    assert files.written(mark) == [str(a), str(b)]


@pytest.mark.parametrize("command, words", [
    (["simulate", "{m}", "--csv", "{d}/r.out", "--json", "{d}/r.out"],
     "--json {d}/r.out: --csv {d}/r.out writes 'r.out' too"),
    (["simulate", "{m}", "--csv", "{d}/r.csv", "--json", "{d}/r.csv-metadata.json"],
     "--csv {d}/r.csv (its metadata) writes 'r.csv-metadata.json' too"),
    (["simulate", "{m}", "--csv", "{m}"], "--csv {m}: would overwrite {m}, which this command reads"),
    (["sweep", "{m}", "--param", "k=100:200:2", "--out", "{d}/s.png", "--plot", "{d}/s.png"],
     "--plot {d}/s.png: --out {d}/s.png writes 's.png' too"),
    (["sensitivity", "{m}", "--wrt", "k", "--json", "{m}"], "--json {m}: would overwrite {m}"),
    (["export", "{m}", "--fmu", "{m}"], "--fmu {m}: would overwrite {m}"),
    (["simulate", "{m}", "--plot", "{d}/r.foo"], "{d}/r.foo: cannot write an image of format 'foo'"),
])
def test_an_output_over_another_or_over_the_model_is_refused_before_the_run(tmp_path, capsys,
                                                                              command, words):
    """Two outputs in one file, or an output over the model file, used to pass: one output
    (or the model itself) was silently lost, with exit status 0."""
    model = tmp_path / "m.yaml"
    model.write_text(BASE, encoding="utf-8")
    fill = {"m": str(model), "d": str(tmp_path)}
    assert main([a.format(**fill) for a in command] + ["--t-end", "0.1"] * (command[0] != "export")) == 1
    err = capsys.readouterr().err
    assert err.startswith("cedecouple: error: ") and words.format(**fill) in err
    assert model.read_text(encoding="utf-8") == BASE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.yaml"], "nothing written before the refusal"


def test_plot_refuses_to_write_over_the_result_it_reads(tmp_path, capsys):
    model = tmp_path / "m.yaml"
    model.write_text(BASE, encoding="utf-8")
    table = tmp_path / "r.svg"  # a CSV by its content, an image by its name
    assert main(["simulate", str(model), "-q", "--t-end", "0.1", "--csv", str(table)]) == 0
    before = table.read_bytes()
    assert main(["plot", str(table), "-o", str(table)]) == 1
    assert f"-o {table}: would overwrite {table}, which this command reads" in capsys.readouterr().err
    assert table.read_bytes() == before
