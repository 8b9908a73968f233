"""Progress in batch logs: plain lines every few percent or every minute, not a bar."""

from __future__ import annotations

import io

from granjet.progress import LogProgress, bar


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_log_gets_a_line_every_five_percent():
    out, clock = io.StringIO(), _Clock()
    p = LogProgress(1000, 0, "slip jet", file=out, clock=clock)
    for _ in range(1000):  # one step a millisecond: the percent rule decides
        clock.t += 0.001
        p.update(1)
        p.set_postfix_str("t=1.00 D_tar/U0")
    p.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 20 and "\r" not in out.getvalue()
    assert lines[-1].startswith("slip jet: 100.0 % (1000/1000 steps")
    assert "t=1.00 D_tar/U0" in lines[-1]


def test_a_slow_run_gets_a_line_every_minute():
    out, clock = io.StringIO(), _Clock()
    p = LogProgress(10**6, 500, "jet", file=out, clock=clock)
    for _ in range(10):  # 10 s per update, 0.01 % each: the minute rule decides
        clock.t += 10.0
        p.update(100)
    assert len(out.getvalue().splitlines()) == 1  # at 60 s
    assert "left" in out.getvalue()


def test_bar_is_plain_when_not_a_terminal():
    assert isinstance(bar(10, 0, "jet", file=io.StringIO()), LogProgress)
