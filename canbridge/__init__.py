"""The DbW CAN bridge, a drop-in for the ROS ACU on MARV's drive-by-wire bus.

- the frames: the DBC codec ``marv_autopilot.wire.dbc`` and ``marv_autopilot/wire/marv.dbc``, the project's
  own DBC (same bytes as the boat's, differences listed in it), which the simulator's units share.
- ``bus.open_bus``: python-can only (``socketcan`` on the boat, ``virtual`` in tests; the SITL
  hands in its own back end, ``sitl.canbus.SimBus``), optional candump/ASC/BLF logging
  (``bus.logged``); ``CanBusError`` when the bus cannot be opened. The bridge knows ``can.BusABC``.
- ``acu.AcuBridge``: unit monitor, 12 V Auto, OCU requests and the ACU's periodic frames.
- ``sender.CommandSender``: the real-time thread that keeps cmdSteeringACU going.

configNCU (641) is sent when the NCU parameters change and at every 12 V Auto rise; the boat's
NCU firmware ignores it (only the simulated NCU in ``sitl.dbw`` applies it).
"""

from canbridge.bus import CanBusError, open_bus

__all__ = ["CanBusError", "open_bus"]
