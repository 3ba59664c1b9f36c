"""quadfo_mav.progress: a tqdm bar on a terminal, one summary line at the end otherwise."""
import io

import pytest

from quadfo_mav.progress import progress


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_quiet_when_not_a_terminal_one_line_at_the_end():
    s = io.StringIO()
    with progress(total=10, unit="flight", desc="campaign", stream=s) as p:
        for _ in range(4):
            p.update(2)
            assert s.getvalue() == ""  # nothing while it runs
        p.note("shard 4/5")
    lines = s.getvalue().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("campaign: 8/10 flight in ") and "flight/s" in lines[0] and "shard 4/5" in lines[0]


def test_resumed_work_counts_but_not_in_the_rate():
    s = io.StringIO()
    with progress(total=10, unit="run", stream=s, initial=6) as p:
        p.update(4)
    assert "10/10 run (6 done before)" in s.getvalue()


def test_line_written_also_when_the_block_raises():
    s = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        with progress(total=3, unit="run", stream=s) as p:
            p.update()
            raise KeyboardInterrupt
    assert s.getvalue().startswith("1/3 run in ")


def test_bar_with_rate_and_eta_on_a_terminal():
    s = Tty()
    with progress(total=5, unit="flight", desc="campaign", stream=s) as p:
        for _ in range(5):
            p.update()
    text = s.getvalue()
    assert "\r" in text and "campaign" in text and "5/5" in text and "flight/s" in text and "<" in text  # ETA
