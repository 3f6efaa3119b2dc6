"""INITIALISING: from boot until the estimator gives a trusted state; not selectable."""

from marv_autopilot.modes.base import Mode


class Initialising(Mode):
    number, name = 16, "INITIALISING"
    allows_arming = False
    user_selectable = False
