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


def test_numeric_rows_are_checked_as_the_string():
    """signals.numeric: the numeric form of a schedule (hosts without String parameters)."""
    from signals.numeric import pulses_from_numbers, schedule_parameters, setpoints_from_numbers

    p = schedule_parameters("0 22 20 0; 5 30 25 10")
    assert setpoints_from_numbers(p.get, 2) == SetpointSchedule.parse("0 22 20 0; 5 30 25 10")
    assert setpoints_from_numbers(p.get, 1) == SetpointSchedule.parse("0 22 20 0")  # rows beyond the count: ignored
    with pytest.raises(ScheduleError, match=r"^parameter schedule_roll_2 = nan: must be finite$"):
        setpoints_from_numbers({**p, "schedule_roll_2": float("nan")}.get, 2)
    with pytest.raises(ScheduleError, match=r"^parameter schedule_t_2 = -1.0: not after schedule_t_1 = 0.0"):
        setpoints_from_numbers({**p, "schedule_t_2": -1.0}.get, 2)
    with pytest.raises(ScheduleError, match=r"^parameter schedule_rows = 33: expected 0 \(use the String "
                                            r"parameter schedule\) to 32 rows$"):
        setpoints_from_numbers(p.get, 33)
    with pytest.raises(ScheduleError, match=r"^parameter pulses_rows = -2: "):
        pulses_from_numbers(p.get, -2)
