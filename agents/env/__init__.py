"""The gymnasium environment (``sar_env.SarEnv``) and what it is made of: the mission's
numbers, the observation (eq. 1), the outcome of a step, the AHP-weighted reward."""
