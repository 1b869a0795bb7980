"""Progress bars: tqdm's count, rate and ETA on a terminal, nothing otherwise."""

from __future__ import annotations

import io
import re
import time

from ibvs_sim.utils.progress import ProgressBar


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_the_count_rate_and_eta() -> None:
    out = _Tty()
    bar = ProgressBar("test1/fampc", stream=out)
    for k in range(1, 31):
        time.sleep(0.005)
        bar(k, 30)
    text = out.getvalue()
    assert "test1/fampc" in text and "30/30" in text
    assert re.search(r"\d+\.\d+step/s|s/step", text)  # the rate
    assert re.search(r"\d\d:\d\d<\d\d:\d\d", text)  # elapsed < remaining (the ETA)
    assert text.endswith("\n")  # closed at the end


def test_a_resumed_count_starts_where_it_was_and_the_unit_is_named() -> None:
    out = _Tty()
    bar = ProgressBar("sweep example", stream=out, unit="episode")
    bar(5, 8)
    assert "5/8" in out.getvalue()
    bar(8, 8)
    assert "8/8" in out.getvalue() and "episode" in out.getvalue()


def test_no_terminal_no_output() -> None:
    out = io.StringIO()
    bar = ProgressBar("x", stream=out)
    for k in range(1, 11):
        bar(k, 10)
    bar.close()
    assert out.getvalue() == ""
    forced = io.StringIO()
    ProgressBar("x", stream=forced, enabled=True)(1, 1)
    assert "1/1" in forced.getvalue()
