"""Published figures the report compares against (Wu et al. 2013, Tables 5-7).

Transcribed from the paper text in ``shared/papers``; per axis (pitch, roll,
yaw). The paper reports one figure per controller and axis for the
simultaneous go-and-return experiment (its Figs. 10, 12, 20).
"""
from __future__ import annotations

#: Table 5: standard deviation of steady-state errors [deg].
WU_TABLE5_SS_STD = {
    "PhysicalLQR": (0.3818, 1.0347, 0.2397),
    "GainScheduledARX": (0.1957, 0.2295, 0.0372),
    "RBFARXLQR": (0.1465, 0.1824, 0.1825),
}
#: Table 6: overshoot of dynamic transition processes [deg].
WU_TABLE6_OVERSHOOT = {
    "PhysicalLQR": (2.02, 3.39, 1.07),
    "GainScheduledARX": (0.85, 2.04, 1.29),
    "RBFARXLQR": (1.12, 0.51, 1.43),
}
#: Table 7: transient time of dynamic transition processes, +-5 % band [s].
WU_TABLE7_TRANSIENT = {
    "PhysicalLQR": (4.3, 6.7, 5.7),
    "GainScheduledARX": (4.3, 4.1, 4.5),
    "RBFARXLQR": (2.3, 1.9, 2.7),
}
