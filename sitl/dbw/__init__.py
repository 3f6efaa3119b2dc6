"""The DbW units of MARV as state machines on a python-can bus (reference sections 2-5).

PDU, NCU, TCU, RCU, OCU and UCU (one module each, what they share in ``base``) each run their
own main loop at their firmware period, see only the frames their receive filters pass, through
RX rings of the firmware's size, and send what the firmware sends. ``DbwSimulation.step(t)``
(``simulation``, the scheduler) reads the bus, runs every loop that is due up to ``t`` in time
order and gives the dynamics ``steering_deg`` (the nozzle) and ``throttle_pct`` (the APS the TCU
applies). Frames between simulated units are delivered directly (they share one bus handle,
which python-can would not echo back).

The real bus's oddities are the default and can be switched off in ``DbwOptions``: the PDU and
UCU are CAN-silent, the OCU's 39 stands in for the PDU's 35, and the OCU sends 1319 on every
~1.1 ms loop pass, which competes for the PDU's 10-entry RX ring (modelled with exact times in
that ring; put on the python-can bus only with ``ocu_flood_on_bus``, because a thousand frames a
second would cost the lockstep SITL its speed). Unlike the boat's NCU firmware, the simulated
NCU honours configNCU 641 (motor current and acceleration) at its next motor configuration.
Each unit's loop runs at a seeded random phase and with a seeded oscillator error of up to 1 %,
so frames from different units do not lock into a fixed order in the PDU's ring. A unit whose
passes have nothing to do until a frame comes, a timer runs out or the 12 V Auto line changes
says until when (``Unit.sleep_until``), and the scheduler skips those passes: the UCU, the RCU
without its radio link, the OCU between frames, and the PDU and TCU once their 12 V Auto sense
has settled (``AutoSense``). The NCU sends log1NCU every second pass and so runs them all.
"""

from sitl.dbw.base import DbwOptions, UnitMode
from sitl.dbw.simulation import DbwSimulation

__all__ = ["DbwOptions", "DbwSimulation", "UnitMode"]
