"""Navigation state: trust in the SBG INS, the fallback EKF, and geodesy.

``ekf`` is the model-predicted fallback filter, ``navigator`` chooses the source the vehicle acts on,
``geodesy`` converts between the local NED frame and latitude/longitude. The sbgECom format is
``marv_autopilot.wire.sbgecom``; the estimator's replay on sea-trial segments is a tool
(``marv_autopilot.tools.estimator_replay``).
"""
