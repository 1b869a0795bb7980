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


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_off_a_terminal_lines_come_at_every_tenth_and_at_the_end() -> None:
    out, clock = io.StringIO(), _Clock()
    bar = ProgressBar("sweep big", stream=out, unit="episode", lines=True, clock=clock)
    bar(0, 432)
    for k in range(1, 433):
        clock.now = 0.5 * k  # 0.5 s per episode: a tenth comes before a minute
        bar(k, 432)
    lines = out.getvalue().splitlines()
    done = [int(ln.split()[2].split("/")[0]) for ln in lines]
    # every 44 episodes (a tenth, rounded up), and at the end: a line a tenth of the way
    assert done == [44, 88, 132, 176, 220, 264, 308, 352, 396, 432]
    assert lines[0] == "sweep big: 44/432 episodes (10 %), 0:22 elapsed, about 3:14 left"
    assert lines[-1] == "sweep big: 432/432 episodes (100 %), 3:36 elapsed"


def test_off_a_terminal_a_slow_job_gets_a_line_every_minute() -> None:
    out, clock = io.StringIO(), _Clock()
    bar = ProgressBar("suite", stream=out, unit="run", lines=True, clock=clock)
    bar(3, 1000)  # three already done: the rate counts the work from here
    clock.now = 61.0
    bar(4, 1000)
    clock.now = 70.0
    bar(5, 1000)  # neither a minute since the last line nor another tenth
    assert out.getvalue().splitlines() == [
        "suite: 4/1000 runs (0 %), 1:01 elapsed, about 16:52:36 left"
    ]


def test_lines_only_where_the_bar_is_off_for_want_of_a_terminal() -> None:
    tty = _Tty()
    bar = ProgressBar("x", stream=tty, lines=True)
    for k in range(11):
        bar(k, 10)
    assert "10/10" in tty.getvalue() and "%|" in tty.getvalue()  # tqdm's bar, not lines
    off = io.StringIO()
    bar = ProgressBar("x", stream=off, enabled=False, lines=True)
    for k in range(11):
        bar(k, 10)
    assert off.getvalue() == ""
