"""Navigation state: the SBG INS over sbgECom, trust evaluation, and the fallback EKF.

``sbgecom`` parses and generates the INS's frames, ``ekf`` is the model-predicted fallback filter,
``navigator`` chooses the source the vehicle acts on, ``replay`` scores it on sea-trial segments.
"""
