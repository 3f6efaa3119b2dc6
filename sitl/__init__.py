"""The simulated MARV: hull dynamics, actuators, sea state, and the edges that put them on the bus.

``dynamics.VesselSim`` integrates the thesis model, ``actuators`` holds the NCU steering and the
engine lag, ``environment.Environment`` the seeded current, wind and waves, and ``trial_replay`` scores
the model against the sea trials (``marv replay``).
"""
