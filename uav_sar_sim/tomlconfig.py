"""Checked reading of TOML configuration, for the simulator's readers.

The reader and its checks are ``sar_common.config``'s, the one the agent side uses
too; this module keeps the names the simulator's modules import.
"""

from __future__ import annotations

from sar_common.config import ConfigError, Table, missions_dir, read_toml, resolve

__all__ = ["ConfigError", "Table", "missions_dir", "read_toml", "resolve"]
