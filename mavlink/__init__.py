"""MARV's MAVLink vehicle: the boat as an ArduPilot-Rover-compatible surface vehicle.

One module per microservice (heartbeat/identity, telemetry, mission, params, ftp, commands),
each a state machine that takes pymavlink messages and time and returns the messages to send,
so it is testable without sockets; ``links`` owns the sockets and ``endpoint`` wires both to
the vehicle. Not to be confused with pymavlink: this package never re-exports it.
"""
