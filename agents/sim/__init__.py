"""This project's simulator as the agent sees it: starting its process on loopback and its
world-control component (reset, mission, events), both over MAVLink only."""
