"""Edges that read devices (serial ports) for the core; no logic beyond the I/O."""
