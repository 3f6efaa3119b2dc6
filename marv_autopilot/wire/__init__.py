"""The wire formats both sides speak, the autopilot and the simulator: sbgECom (``sbgecom``) and the DbW bus's DBC (``dbc``)."""
