"""The simulator's own probes and planned flights, beside the data path, not on it.

Step responses of the controller (``response``), the survivor's answer to approach
speed (``approach_probe``, ``braking_approach``) and the route planner of the scripted
flight (``waypoints``): each drives a ``Simulator`` directly, with no MAVLink between.
"""
