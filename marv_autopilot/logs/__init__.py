"""Logs the product writes: the signal log at the control rate (``signals``)."""
