"""The sidecar process that writes the sheet files and history.png (ctubes.runs.sidecar): same bytes as the run's
own process, failures reported as they would be there, and a fallback when it cannot run."""

from __future__ import annotations

import errno
from dataclasses import replace

import numpy as np
import pytest

import ctubes
from ctubes.fabrication import FabricationOptions
from ctubes.fabrication.drawing import SheetDrawing, Text
from ctubes.fabrication.layout import SHEET_WRITERS, _write_sheets, plan, sheet_jobs
from ctubes.runs import sidecar
from ctubes.runs.pipeline import _collect
from ctubes.runs.sidecar import WRITERS, Sidecar

COLORS = {"cut": "#ff0000", "cut_inner": "#0000ff", "score": "#00aa00", "engrave": "#000000"}
RECORDS = [{"history": [{"objective": 2.0, "terms": {"closure": 1.0}}, {"objective": 1.0, "terms": {"closure": 0.5}}]}]


def _drawings():
    """Two small hand-made sheets (no tube, no JAX) and options asking for every sheet format."""
    square = np.array([[10.0, 10.0], [40.0, 10.0], [40.0, 40.0], [10.0, 40.0]])
    sheets = [SheetDrawing(k, 100.0, 80.0, outlines=[square + k], circles=[(20.0, 20.0, 2.0)], cut_lines=[square[:2]],
                           score=[square[1:3], square[2:]], score_kinds=["mountain", "valley"], engrave=[square[:2]],
                           texts=[Text(f"A{k + 1}", 25.0, 25.0, 30.0, 5.0)], parts=[f"A{k + 1}"]) for k in range(2)]
    options = FabricationOptions(formats=("svg", "dxf", "pdf", "png"), per_sheet_files=True, units="mm",
                                 cut_color=COLORS["cut"], inner_cut_color=COLORS["cut_inner"],
                                 score_color=COLORS["score"], engrave_color=COLORS["engrave"])
    return sheets, options


@pytest.fixture(scope="module")
def drawings():
    return _drawings()


def test_every_sheet_writer_is_one_the_sidecar_knows():
    assert set(SHEET_WRITERS) <= set(WRITERS)
    for name in SHEET_WRITERS:
        assert WRITERS[name][1].removeprefix("_") == SHEET_WRITERS[name].__name__.removeprefix("_")


def _same_bytes_and_failures(tmp_path, sheets, options):
    tmp_path.mkdir(parents=True, exist_ok=True)
    here, there = tmp_path / "here", tmp_path / "there"
    files = _write_sheets(sheets, options, here)
    (tmp_path / "a_file").write_text("not a folder")
    side = Sidecar()
    side.submit(sheet_jobs(sheets, options, there))
    side.submit([("history", "history", (RECORDS, there / "history.png"), {}),
                 ("bad", "svg", (there / "bad.svg", "not sheets", "mm", COLORS, 0.1, 1.0), {}),
                 ("blocked", "svg", (tmp_path / "a_file" / "x.svg", sheets, "mm", COLORS, 0.1, 1.0), {})])
    answer = side.wait()
    assert answer.keys() == set(files) | {"history", "bad", "blocked"}
    assert all(answer[key] is None for key in [*files, "history"])
    for key, path in files.items():
        assert (there / path.name).read_bytes() == path.read_bytes(), key
    assert (there / "history.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert isinstance(answer["bad"], Exception) and not isinstance(answer["bad"], OSError)
    assert isinstance(answer["blocked"], OSError) and answer["blocked"].errno in (errno.EEXIST, errno.ENOTDIR)
    assert side._proc is None  # closed after answering


def test_the_sidecar_writes_the_bytes_this_process_writes_and_sends_back_what_failed(tmp_path, drawings):
    sheets, options = drawings
    _same_bytes_and_failures(tmp_path, sheets, replace(options, formats=("svg", "png")))  # every format: -m slow


@pytest.mark.slow
def test_the_sidecar_writes_a_tube_s_sheets_as_this_process_does(tmp_path):
    X = ctubes.sample_spline(ctubes.sample_curve("circle", 12), 41, closed=True)
    tube = ctubes.build_tube(X, ctubes.regular_polygon(4, 0.2))
    options = FabricationOptions(scale=40, formats=("svg", "dxf", "pdf", "png"), per_sheet_files=True)
    _same_bytes_and_failures(tmp_path, plan(tube, options)["drawings"], options)
    sheets, options = _drawings()
    _same_bytes_and_failures(tmp_path / "hand-made", sheets, options)


def test_a_sidecar_that_cannot_start_leaves_the_jobs_to_this_process(tmp_path, monkeypatch, drawings):
    sheets, options = drawings

    def no_process(*args, **kwargs):
        raise OSError(errno.EAGAIN, "no more processes")

    monkeypatch.setattr(sidecar.subprocess, "Popen", no_process)
    side = Sidecar()
    jobs = sheet_jobs(sheets, options, tmp_path)
    side.submit(jobs)
    assert side.wait() == {key: None for key, *_ in jobs}
    assert all(args[0].is_file() for _, _, args, _ in jobs)


def test_a_sidecar_that_dies_leaves_the_jobs_to_this_process_and_no_partial_file(tmp_path, drawings):
    sheets, options = drawings
    side = Sidecar()
    side._proc.kill()
    jobs = sheet_jobs(sheets, options, tmp_path)
    (tmp_path / ".strips.pdf.abc123.tmp").write_bytes(b"half a PDF")
    side.submit(jobs)
    assert side.wait() == {key: None for key, *_ in jobs}
    assert all(args[0].is_file() for _, _, args, _ in jobs)
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(("setting", "expected"), [("0", False), ("1", True)])
def test_the_environment_variable_decides_whether_a_sidecar_is_wanted(monkeypatch, setting, expected):
    monkeypatch.setenv(sidecar.ENV, setting)
    assert sidecar.wanted() is expected


def test_without_the_variable_a_process_that_has_matplotlib_already_wants_none(monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib  # noqa: F401

    monkeypatch.delenv(sidecar.ENV, raising=False)
    assert sidecar.wanted() is False


@pytest.mark.parametrize(("load", "expected"), [(0.3, True), (100.0, False)])
def test_without_the_variable_a_sidecar_is_wanted_only_with_a_core_to_spare(monkeypatch, load, expected):
    monkeypatch.delenv(sidecar.ENV, raising=False)
    monkeypatch.setattr(sidecar, "_HEAVY", ("no_such_module_for_the_test",))
    monkeypatch.setattr(sidecar.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(sidecar.os, "getloadavg", lambda: (load, load, load))
    assert sidecar.wanted() is expected


class _Answered:
    """Stands in for a Sidecar that has answered."""

    def __init__(self, answer):
        self.answer = answer

    def wait(self):
        return dict(self.answer)


def test_a_sheet_file_that_failed_in_the_sidecar_fails_the_fabrication_as_it_would_here():
    files, notes, logged = {"svg": "strips.svg", "assembly": "assembly.png"}, [], []
    summary = {"segments": 3, "sheets": 1}
    status, message, summary, history, note = _collect(
        _Answered({"history": None, "svg": None, "pdf": ValueError("no page")}), [{"history": []}], files, summary,
        notes, logged.append, "ok", "")
    assert status == "fabrication_failed" and message == "fabrication failed: ValueError: no page"
    assert files == {} and summary["failed"] == "fabrication_failed" and summary["sheets"] is None
    assert notes == [message] and logged == [f"error: {message}"]
    assert (history, note) == ("history.png", None)


def test_a_history_plot_that_failed_is_a_note_and_an_oserror_is_raised():
    files = {"svg": "strips.svg"}
    status, _, summary, history, note = _collect(
        _Answered({"history": RuntimeError("no font"), "svg": None}), [{"history": []}], files,
        {"segments": 3, "sheets": 1}, [], print, "ok", "")
    assert status == "ok" and files == {"svg": "strips.svg"} and summary == {"segments": 3, "sheets": 1}
    assert history is None and note == "history.png skipped: RuntimeError: no font"
    full = OSError(errno.ENOSPC, "No space left on device", "strips.pdf")
    with pytest.raises(OSError) as raised:
        _collect(_Answered({"pdf": full}), [], {}, {}, [], print, "ok", "")
    assert raised.value.errno == errno.ENOSPC and raised.value.filename == "strips.pdf"


def test_jobs_name_their_files_first_in_the_order_the_sheets_were_written(drawings, tmp_path):
    sheets, options = drawings
    jobs = sheet_jobs(sheets, options, tmp_path)
    kinds = [key for key, *_ in jobs]
    assert kinds[:2] == ["svg", "dxf"] and kinds[-2:] == ["pdf", "png"]
    assert all(args[0].parent == tmp_path for _, _, args, _ in jobs)
