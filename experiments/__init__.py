"""Experiments on the testbed and the 6-DOF quadrotor: system files, runs, metrics, report."""
