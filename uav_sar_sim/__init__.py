"""uav-sar-sim: a PyBullet quadrotor world for human-aware search-and-rescue planning."""

__version__ = "0.1.0"
