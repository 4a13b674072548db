"""Flying a trained or scripted policy on a vehicle over MAVLink (``uav-sar-agent fly``):
preflight, the mission area, the survivor, the flight and how it ends."""
