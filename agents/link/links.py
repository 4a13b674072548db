"""MAVLink links that installed packages offer by name (the ``mavlink_links`` entry points).

A simulator package registers a factory that builds its world inside this
process and returns only the client's end of an in-memory MAVLink link: an
object with ``write(bytes)``, a non-blocking ``read() -> bytes`` and
``close()``. The agent imports nothing of the simulator; it asks for a link
by name and flies whatever answers on it.
"""

from __future__ import annotations

from importlib.metadata import distributions, entry_points
from typing import Any

from agents.link.mavlink_transport import ByteEndpoint

LINK_GROUP = "mavlink_links"
DEFAULT_LINK = "uav-sar-sim"


class LinkNotFound(LookupError):
    """No installed package offers a MAVLink link of that name."""


def registered_links() -> list[str]:
    """The names of the links installed packages offer."""
    return sorted(ep.name for ep in entry_points(group=LINK_GROUP))


def open_link(name: str = DEFAULT_LINK, **options: Any) -> ByteEndpoint:
    """Build the link registered as ``name``; ``options`` go to its factory."""
    found = [ep for ep in entry_points(group=LINK_GROUP) if ep.name == name]
    if not found:
        known = ", ".join(registered_links()) or "none"
        raise LinkNotFound(
            f"no MAVLink link {name!r} in the {LINK_GROUP!r} entry points (installed: {known}); "
            "install the simulator package (pip install -e .) or give an endpoint"
            + _stale_metadata_hint(name)
        )
    link = found[0].load()(**options)
    if not isinstance(link, ByteEndpoint):
        raise TypeError(f"MAVLink link {name!r} returned {link!r}, not a write()/read() object")
    return link


def _stale_metadata_hint(name: str = DEFAULT_LINK) -> str:
    """Where a package of that name has metadata without the link: old metadata (an
    ``*.egg-info`` folder in the current directory) hides the installed package's."""
    places = [
        str(d.locate_file(""))
        for d in distributions(name=name)
        if not d.entry_points.select(group=LINK_GROUP, name=name)
    ]
    if not places:
        return ""
    return f"; metadata of {name} without it found in {', '.join(places)} (remove stale *.egg-info)"
