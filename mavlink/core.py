"""What every service shares: who sent a message, where a reply goes, and addressing rules."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Protocol

from mavlink.dialect import mav

AUTOPILOT_COMPID = mav.MAV_COMP_ID_AUTOPILOT1
_text_ids = itertools.count()


@dataclass(frozen=True, slots=True)
class Sender:
    """The system/component a message came from and the opaque route (link peer) back to it."""

    sysid: int
    compid: int
    route: Any = None


@dataclass(frozen=True, slots=True)
class Out:
    """A message to send: to one requester (``to``), to every peer of one ``link`` (a stream), or
    to every link (neither)."""

    msg: Any
    to: Sender | None = None
    link: Any = None


def reply(msg: Any, to: Sender) -> Out:
    """Address ``msg`` to ``to``: fill its target fields and route it back on its link."""
    if hasattr(msg, "target_system"):
        msg.target_system = to.sysid
    if hasattr(msg, "target_component"):
        msg.target_component = to.compid
    return Out(msg, to)


def addressed_to(msg: Any, sysid: int) -> bool:
    """True if ``msg`` is for this vehicle: broadcast (target 0) or our sysid, compid 0 or 1."""
    target_system = getattr(msg, "target_system", 0)
    if target_system not in (0, sysid):
        return False
    return getattr(msg, "target_component", 0) in (0, AUTOPILOT_COMPID)


def statustext(text: str, severity: int = mav.MAV_SEVERITY_INFO) -> list[Any]:
    """STATUSTEXT messages for ``text``: chunks of 50 characters share an id when it is longer."""
    data = text.encode("ascii", "replace")
    if len(data) <= 50:
        return [mav.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
    text_id = next(_text_ids) % 65535 + 1
    return [mav.MAVLink_statustext_message(severity, c, text_id, n) for n, c in enumerate(chunks)]


class Service(Protocol):
    """A microservice: reacts to messages and to time, returns what to send."""

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        ...

    def tick(self, t: float) -> list[Out]:
        ...


def decode_text(raw: bytes | str) -> str:
    """A fixed-size MAVLink char field as text: all bytes count, a NUL ends it early."""
    if isinstance(raw, str):
        raw = raw.encode("latin-1", "replace")
    return raw.split(b"\0", 1)[0].decode("ascii", "replace")
