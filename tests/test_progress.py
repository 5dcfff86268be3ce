"""The progress bar: drawn on a TTY or when forced, silent otherwise, never a warning."""

import io

import pytest

from pso_mission.progress import Progress, format_duration, progress


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_draws_on_a_tty_and_ends_the_line():
    stream = FakeTTY()
    with Progress(4, "sweep", stream=stream, min_interval_s=0) as bar:
        for _ in range(4):
            bar.update()
    text = stream.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1
    last = text.rstrip("\n").split("\r")[-1]
    assert last.startswith("sweep [") and "4/4" in last and "100%" in last and "0:00 left" in last


@pytest.mark.parametrize("enabled", [None, False])
def test_silent_when_not_a_tty_or_quiet(enabled):
    stream = io.StringIO() if enabled is None else FakeTTY()
    assert list(progress(range(3), label="x", stream=stream, enabled=enabled)) == [0, 1, 2]
    assert stream.getvalue() == ""


def test_throttles_redraws_but_always_draws_the_end():
    stream = FakeTTY()
    with Progress(1000, stream=stream, min_interval_s=3600) as bar:
        for _ in range(1000):
            bar.update()
    frames = stream.getvalue().split("\r")[1:]
    assert len(frames) <= 3 and "1000/1000" in frames[-1]


def test_unknown_total_counts_only():
    stream = FakeTTY()
    with Progress(None, "fly", stream=stream) as bar:
        bar.update(5)
    assert "5 done" in stream.getvalue() and "[" not in stream.getvalue()


def test_close_is_idempotent_and_bar_half_full():
    bar = Progress(10, stream=FakeTTY(), enabled=True)
    bar.update(5)
    line = bar.line()
    assert line.count("#") == Progress.width // 2 and "5/10" in line and " 50%" in line
    bar.close()
    bar.close()
    assert bar.stream.getvalue().count("\n") == 1


@pytest.mark.parametrize("seconds,text", [(0, "0:00"), (75.2, "1:15"), (3725, "1:02:05"), (float("inf"), "?"), (float("nan"), "?")])
def test_format_duration(seconds, text):
    assert format_duration(seconds) == text
