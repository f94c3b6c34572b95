"""Meshcat servers bind localhost unless asked otherwise (viewer.py)."""

import gc
from pathlib import Path

import pytest

from drake_phri.experiments.viewer import start_meshcat


def _listen_addresses(port: int) -> set[str]:
    """The local addresses (hex, /proc/net/tcp and tcp6) listening on `port`."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:  # 0A = LISTEN
                found.add(address)
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_meshcat_listens_on_localhost_by_default_and_on_every_interface_when_asked():
    meshcat = start_meshcat()
    port = meshcat.port()
    assert meshcat.web_url() == f"http://localhost:{port}"
    assert _listen_addresses(port) == {"0100007F"}  # 127.0.0.1 only
    del meshcat
    gc.collect()
    opened = start_meshcat("*")
    anywhere = {"00000000", "0" * 32}  # 0.0.0.0 or ::
    assert _listen_addresses(opened.port()) & anywhere
    del opened
    gc.collect()
