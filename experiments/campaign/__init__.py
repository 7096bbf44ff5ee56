"""Robustness campaigns (DESIGN.md section 8): see :mod:`experiments.campaign.cli`."""
