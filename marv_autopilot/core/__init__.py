"""The pure, clock-driven autopilot: state and time in, commands and events out; no sockets, buses or files."""
