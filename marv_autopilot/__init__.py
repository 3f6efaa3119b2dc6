"""MARV Autopilot core: vehicle modes, guidance, control, estimation, parameters and missions.

Everything in this package is pure and clock-driven: it takes state and time and returns
commands. Sockets, CAN and files live at the edges (``mavlink``, ``canbridge``, ``sitl``,
``marv_autopilot.app``).
"""

__version__ = "0.1.0"
PRODUCT_NAME = "MARV Autopilot"
