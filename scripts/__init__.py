"""Maintenance scripts and the demo (`make demo`), run from the repository root; not installed."""
