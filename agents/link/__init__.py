"""The MAVLink client for any PX4 or ArduPilot multicopter: transport, connection, commands,
the frame stepper, flight actions and the telemetry snapshot (``mavlink_client`` composes
them). Standard messages only; nothing here knows the simulator."""
