"""Setpoint and pulse schedules."""
import pytest

from signals.schedule import PulseSchedule, ScheduleError, SetpointSchedule


def test_setpoint_schedule_holds_each_row_from_its_time():
    s = SetpointSchedule.parse("0 22 20 0; 5 30 25 10; 30 22 20 0")
    assert s.value(0.0) == (22, 20, 0)
    assert s.value(4.9) == (22, 20, 0)
    assert s.value(50 * 0.1) == (30, 25, 10)  # 5.000000000000001 or 4.999999999999999 both switch
    assert s.value(0.1 * 49.99999999999) == (30, 25, 10)
    assert s.value(29.99) == (30, 25, 10)
    assert s.value(1e6) == (22, 20, 0)
    assert SetpointSchedule.parse(s.to_text()) == s
    assert SetpointSchedule.parse("1 22 20 0").value(0.0) == (22, 20, 0)


def test_pulses_add_on_half_open_intervals():
    p = PulseSchedule.parse("1 1 20 0 0 0; 1.5 1 0 -20 0 5")
    assert p.value(0.99) == (0, 0, 0, 0)
    assert p.value(1.0) == (20, 0, 0, 0)
    assert p.value(1.6) == (20, -20, 0, 5)
    assert p.value(2.0) == (0, -20, 0, 5)
    assert p.value(2.5) == (0, 0, 0, 0)
    assert PulseSchedule.parse("").value(3.0) == (0, 0, 0, 0)
    assert PulseSchedule.parse(p.to_text()) == p


@pytest.mark.parametrize("text, match", [
    ("0 22 20", "row 1 .*expected 4 numbers, got 3"),
    ("0 22 20 0; 0 30 25 10", "row 2: time 0.0 is not after 0.0"),
    ("0 22 x 0", "row 1 .*could not convert"),
    ("0 22 nan 0", "row 1 .*finite"),
    ("", "empty"),
])
def test_bad_setpoint_schedules_name_the_row(text, match):
    with pytest.raises(ScheduleError, match=match):
        SetpointSchedule.parse(text)


def test_bad_pulse_duration():
    with pytest.raises(ScheduleError, match="pulse row 1: duration -1.0 must be positive"):
        PulseSchedule.parse("1 -1 0 0 0 0")
