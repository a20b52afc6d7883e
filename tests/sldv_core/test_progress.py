"""sldv_core.progress: the counter says how long is left once it has run a second, from the rate so far."""

from __future__ import annotations

import io

from sldv_core.progress import Progress, duration


class Clock:
    """Seconds that the test sets: the time left is then exact."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_time_left_from_the_rate_so_far():
    out, clock = io.StringIO(), Clock()
    p = Progress(out, clock=clock)
    p.count("points aimed", 100, 1000)  # the first report: no rate yet
    clock.now += 0.5
    p.count("points aimed", 300, 1000)  # 200 in 0.5 s: too early to say
    clock.now += 4.5
    p.count("points aimed", 600, 1000)  # 500 in 5 s since the first: 400 left, 4 s
    clock.now += 4.0
    p.count("points aimed", 1000, 1000)  # done: no time left
    assert out.getvalue().splitlines() == [
        "  points aimed: 100/1000",
        "  points aimed: 300/1000",
        "  points aimed: 600/1000 (about 4 s left)",
        "  points aimed: 1000/1000",
    ]


def test_a_new_count_starts_its_own_clock():
    out, clock = io.StringIO(), Clock()
    p = Progress(out, clock=clock)
    p.count("a", 1, 2)
    clock.now += 60
    p.count("b", 1, 4)  # another count: its rate is not the first one's
    clock.now += 120
    p.count("b", 2, 4)
    assert out.getvalue().splitlines() == ["  a: 1/2", "  b: 1/4", "  b: 2/4 (about 4 min left)"]


def test_durations_read_as_people_say_them():
    assert [duration(s) for s in (0.2, 7.6, 89, 150, 5400, 9000)] == ["1 s", "8 s", "89 s", "3 min", "1.5 h", "2.5 h"]
