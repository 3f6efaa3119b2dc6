"""HOLD: zero throttle, steering centred; the boat drifts (the default failsafe action)."""

from marv_autopilot.modes.base import Mode


class Hold(Mode):
    number, name = 4, "HOLD"
