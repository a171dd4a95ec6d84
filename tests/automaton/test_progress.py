"""The shared progress display: bars on stderr named by task, nothing when disabled."""

from __future__ import annotations

import pytest

from automaton.progress import progress_display


def test_bars_go_to_stderr_one_per_task(capsys: pytest.CaptureFixture[str]) -> None:
    with progress_display(True) as progress:
        progress("check", 0, 4)
        progress("fuzz", 3, 10)
        progress("check", 4, 4)
    out, err = capsys.readouterr()
    assert out == ""  # stdout stays free for the command's own output (a trace, JSON)
    assert "check" in err and "4/4" in err and "fuzz" in err and "3/10" in err


def test_a_zero_total_is_a_finished_bar_not_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    with progress_display(True) as progress:
        progress("perception", 0, 0)
    assert "0/1" in capsys.readouterr().err


def test_disabled_writes_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    with progress_display(False) as progress:
        progress("check", 1, 2)
    assert capsys.readouterr() == ("", "")
