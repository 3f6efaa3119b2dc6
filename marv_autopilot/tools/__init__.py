"""Offline work on logs and runs: system identification, plots, the estimator replay, campaigns."""
