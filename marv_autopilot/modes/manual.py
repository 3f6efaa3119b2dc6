"""MANUAL: the operator rides; the autopilot commands nothing."""

from marv_autopilot.modes.base import Mode


class Manual(Mode):
    number, name = 0, "MANUAL"
