"""uav-sar-sim: a PyBullet quadrotor world for human-aware search-and-rescue planning."""

import os as _os

__version__ = "0.1.0"


def _import_pybullet_quietly() -> None:
    """Import PyBullet once with stderr closed: its C library prints a build-time banner there.

    Later ``import pybullet`` statements get the loaded module and print nothing, so a
    command's stderr carries only its own messages. An import error still raises.
    """
    try:
        saved = _os.dup(2)
    except OSError:
        return
    try:
        devnull = _os.open(_os.devnull, _os.O_WRONLY)
        try:
            _os.dup2(devnull, 2)
            try:
                import pybullet  # noqa: F401
            except ImportError:
                pass
        finally:
            _os.dup2(saved, 2)
            _os.close(devnull)
    finally:
        _os.close(saved)


_import_pybullet_quietly()
