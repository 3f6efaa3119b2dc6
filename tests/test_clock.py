"""The one clock: lockstep jumps, real time follows the (scaled) wall clock."""

import pytest

from marv_autopilot.app.clock import LockstepClock, RealTimeClock, make_clock


class FakeWall:
    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def monotonic(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def test_lockstep_clock_jumps_to_the_requested_time_without_sleeping():
    clock = LockstepClock()
    clock.wait_until(0.01)
    clock.wait_until(5.0)
    assert clock.now() == 5.0


def test_lockstep_clock_never_runs_backwards():
    clock = LockstepClock(start=2.0)
    clock.wait_until(1.0)
    assert clock.now() == 2.0


def test_real_time_clock_follows_the_wall_clock_scaled_by_speedup():
    wall = FakeWall()
    clock = RealTimeClock(speedup=4.0, monotonic=wall.monotonic, sleep=wall.sleep)
    wall.now += 0.5
    assert clock.now() == pytest.approx(2.0)


def test_real_time_clock_sleeps_the_wall_time_that_remains():
    wall = FakeWall()
    clock = RealTimeClock(speedup=2.0, monotonic=wall.monotonic, sleep=wall.sleep)
    clock.wait_until(1.0)
    assert clock.now() >= 1.0
    assert sum(wall.slept) == pytest.approx(0.5)


def test_speedup_zero_means_lockstep_and_negative_is_refused():
    assert isinstance(make_clock(0), LockstepClock)
    assert isinstance(make_clock(1.0), RealTimeClock)
    with pytest.raises(ValueError):
        RealTimeClock(speedup=-1)
