"""INITIALISING: from boot until the estimator gives a trusted state; not selectable."""

from marv_autopilot.core.modes.base import Mode, ModeNumber


class Initialising(Mode):
    number = ModeNumber.INITIALISING
    allows_arming = False
    user_selectable = False
