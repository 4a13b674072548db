"""The agent side: MAVLink client, gymnasium environment, AHP reward, replay, TD3 / DDPG / AHP-TD3."""
