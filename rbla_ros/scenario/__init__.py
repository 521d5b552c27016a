"""Fault scenarios: their files, the checks on a run's recording, and the reports (pure)."""
