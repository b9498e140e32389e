"""Batch evaluation of scenarios without DDS: runner, metrics, reports, comparison suites, plots."""
