"""MANUAL: the operator rides; the autopilot commands nothing."""

from marv_autopilot.core.modes.base import Mode, ModeNumber


class Manual(Mode):
    number = ModeNumber.MANUAL
