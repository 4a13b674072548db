"""What the simulator (``uav_sar_sim``) and the agent side (``agents``) share: reading
the project's data files (``config``) and command-line help (``cli_help``).

It imports neither side, so the agent side stays free of the simulator.
"""
