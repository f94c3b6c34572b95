"""Meshcat servers of drake_phri's commands: on localhost unless asked otherwise.

Drake's Meshcat listens on every interface by default (MeshcatParams.host = "*"), while
it prints a localhost URL: anyone on the network could then watch or drive the viewer.
`start_meshcat` binds localhost; `--meshcat-host 0.0.0.0` (simulate) opens it on purpose.
"""

from __future__ import annotations

DEFAULT_HOST = "localhost"


def start_meshcat(host: str = DEFAULT_HOST, port: int | None = None):
    """A pydrake Meshcat listening on `host` (a name or address; "*" = every interface)
    and `port` (None = the first free one from 7000)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = host
    if port is not None:
        params.port = int(port)
    return Meshcat(params)
