"""MARV Autopilot: the autopilot companion and its tools, in rooms that say what may do I/O.

``wire`` (the sbgECom and DBC formats) and ``core`` (modes, guidance, control, estimation, parameters,
missions: pure and clock-driven) do none; ``files`` reads and writes files; the edges beside this package
(``mavlink``, ``canbridge``, ``sitl``), then ``app`` (wiring), ``tools`` (sysid, plots, campaigns) and
``commands`` (the ``marv`` subcommands) do the rest. Each room imports only from those before it; the
rooms and their seams are in docs/interfaces.md.
"""

__version__ = "0.1.0"
PRODUCT_NAME = "MARV Autopilot"
