"""Robustness campaigns (docs/design.md section 8): see :mod:`experiments.campaign.cli`."""
