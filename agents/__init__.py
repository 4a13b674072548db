"""The agent side: MAVLink client, gymnasium environment, AHP reward, replay, TD3 / DDPG / AHP-TD3.

The subpackages follow the data path: ``link`` (the MAVLink client), ``sim`` (this
project's simulator process and world control), ``env`` (the gymnasium environment,
observation, reward, AHP), ``learn`` (TD3 family, replay, the episode loop, training,
evaluation), ``fly`` (flying a policy on a vehicle), ``perception`` and ``search``.

Importing the package registers the environment with gymnasium:
``gymnasium.make("UavSar-v0", mission="e2")``, or ``gymnasium.make("agents:UavSar-v0")``
from a process that has not imported it yet. ``UavSar-<mission>-v0`` names the
shipped missions directly (train, e1, e2, e3).
"""

import gymnasium as _gym

ENV_ID = "UavSar-v0"
_ENTRY_POINT = "agents.env.sar_env:SarEnv"

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="agents.env.sar_env:SarEnv")
    for _name in ("train", "e1", "e2", "e3"):
        _gym.register(
            id=f"UavSar-{_name}-v0",
            entry_point="agents.env.sar_env:SarEnv",
            kwargs={"mission": _name},
        )
