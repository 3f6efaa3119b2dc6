"""HOLD: zero throttle, steering centred; the boat drifts (the default failsafe action)."""

from marv_autopilot.core.modes.base import Mode, ModeNumber


class Hold(Mode):
    number = ModeNumber.HOLD
