"""Parameter protocol: list, read by name or index, set; ArduPilot C-cast encoding.

The list is ``marv_autopilot.core.params.PARAMETERS`` in declaration order, so indices never change
while a GCS is connected. Integers go out as their float value (C-cast) with type INT32 and
floats as REAL32; every reply echoes the parameter's own type, which MAVSDK insists on. A refused
set answers with the unchanged value and a STATUSTEXT saying why. A read or set of the same
parameter asked again within ``ASKED_AGAIN_S`` is a client retrying over a losing link: it is
answered twice, as the mission service answers a repeated request.
"""

from __future__ import annotations

import math
from typing import Any

from marv_autopilot.core.params import INT, ParamStore, definition
from mavlink.core import Out, Sender, decode_text, reply, statustext
from mavlink.dialect import mav

PARAM_TYPE = {INT: mav.MAV_PARAM_TYPE_INT32, "float": mav.MAV_PARAM_TYPE_REAL32}
STREAM_RATE_HZ = 400.0   # PARAM_VALUE per second during a list download on a network link
PARAM_ERROR_DOES_NOT_EXIST = 1
PARAM_ERROR_VALUE_OUT_OF_RANGE = 2
ASKED_AGAIN_S = 2.0      # a read/set of the same name this soon after the last one is a retry


class ParamService:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET over a ``ParamStore``."""

    def __init__(self, store: ParamStore, rate_hz: float = STREAM_RATE_HZ) -> None:
        self.store = store
        self.rate_hz = rate_hz
        self._names = [p.name for p in store]
        self._streams: dict[tuple[int, int], tuple[Sender, int]] = {}   # requester -> next index
        self._last_tick: float | None = None
        self._budget = 0.0
        self._asked: dict[tuple[int, int, str, str], float] = {}   # (sysid, compid, kind, name) -> t

    def value_msg(self, index: int) -> Any:
        name = self._names[index]
        p = definition(name)
        return mav.MAVLink_param_value_message(name.encode(), float(self.store[name]), PARAM_TYPE[p.type],
                                               len(self._names), index)

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self._streams[(sender.sysid, sender.compid)] = (sender, 0)   # a new request restarts it
            return []
        if kind == "PARAM_REQUEST_READ":
            return self._twice_if_asked_again(kind, str(msg.param_index) + decode_text(msg.param_id), sender, t,
                                              self._read(msg, sender))
        if kind == "PARAM_SET":
            return self._twice_if_asked_again(kind, decode_text(msg.param_id), sender, t, self._set(msg, sender))
        return []

    def _twice_if_asked_again(self, kind: str, name: str, sender: Sender, t: float, out: list[Out]) -> list[Out]:
        key = (sender.sysid, sender.compid, kind, name)
        again = t - self._asked.get(key, -math.inf) < ASKED_AGAIN_S
        self._asked = {k: v for k, v in self._asked.items() if t - v < ASKED_AGAIN_S}   # stays small
        self._asked[key] = t
        if not again:
            return out
        return out + [o for o in out if o.msg.get_type() == "PARAM_VALUE"]

    def _read(self, msg: Any, sender: Sender) -> list[Out]:
        name = decode_text(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(self._names):
                return [reply(self.value_msg(msg.param_index), sender)]
            return [reply(mav.MAVLink_param_error_message(0, 0, name.encode(), msg.param_index,
                                                          PARAM_ERROR_DOES_NOT_EXIST), sender)]
        if name in self._names:
            return [reply(self.value_msg(self._names.index(name)), sender)]
        return [reply(mav.MAVLink_param_error_message(0, 0, name.encode(), -1, PARAM_ERROR_DOES_NOT_EXIST),
                      sender)]

    def _set(self, msg: Any, sender: Sender) -> list[Out]:
        name = decode_text(msg.param_id)
        if name not in self._names:
            return [reply(mav.MAVLink_param_error_message(0, 0, name.encode(), -1, PARAM_ERROR_DOES_NOT_EXIST),
                          sender)] + [reply(s, sender) for s in
                                      statustext(f"Param {name!r} does not exist", mav.MAV_SEVERITY_WARNING)]
        index = self._names.index(name)
        try:
            self.store.set(name, msg.param_value)   # C-cast: an integer arrives as its exact float
        except ValueError as exc:
            out = [reply(s, sender) for s in statustext(f"Param set rejected: {exc}", mav.MAV_SEVERITY_WARNING)]
            out.append(reply(mav.MAVLink_param_error_message(0, 0, name.encode(), index,
                                                             PARAM_ERROR_VALUE_OUT_OF_RANGE), sender))
            return [reply(self.value_msg(index), sender)] + out
        except OSError as exc:   # the store could not be written: the value is live but not persisted
            return [Out(self.value_msg(index))] + [reply(s, sender) for s in statustext(
                f"Param {name} not saved: {exc.strerror}", mav.MAV_SEVERITY_ERROR)]
        return [Out(self.value_msg(index))]   # every GCS learns the new value

    def tick(self, t: float) -> list[Out]:
        """Stream list downloads, paced to ``rate_hz`` shared by all requesters."""
        if not self._streams:   # the usual tick: no download under way
            self._last_tick = t
            self._budget = 0.0
            return []
        dt = 0.0 if self._last_tick is None else max(0.0, t - self._last_tick)
        self._last_tick = t
        gained = dt * self.rate_hz if dt > 0 else 1.0   # stepped without time: one per tick
        self._budget = min(self._budget + gained, max(1.0, self.rate_hz * 0.1))
        out: list[Out] = []
        while self._budget >= 1.0 and self._streams:
            for key, (sender, index) in list(self._streams.items()):
                out.append(reply(self.value_msg(index), sender))
                self._budget -= 1.0
                if index + 1 >= len(self._names):
                    del self._streams[key]
                else:
                    self._streams[key] = (sender, index + 1)
        return out
