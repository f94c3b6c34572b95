"""A local rosmaster on a free port: for the dry run on the fake PR2 and the tests.

Never on ROS's fixed 11311 (a lab's own master may be there). A real PR2 run uses the
robot's master instead (ROS_MASTER_URI).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
from typing import Optional

from drake_phri.hardware.ros.bridge_checks import master_answers, wait_for
from drake_phri.hardware.ros.rosenv import subprocess_env


def free_port() -> int:
    """A TCP port nothing listens on now, other than 11311."""
    while True:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port != 11311:
            return port


def ros_env(uri: str, home: str, base: Optional[dict] = None) -> dict:
    """An environment whose ROS nodes use the master at `uri` on this machine's
    loopback, with ROS's logs under `home`."""
    env = subprocess_env(base)
    env.update(ROS_MASTER_URI=uri, ROS_IP="127.0.0.1", ROS_HOME=home,
               ROS_LOG_DIR=os.path.join(home, "log"))
    env.pop("ROS_HOSTNAME", None)
    return env


class RosMaster:
    """`rosmaster --core` on a free port; stop() kills it (also mid-run, for tests)."""

    def __init__(self, home: str, port: int = 0):
        self.home = str(home)
        self.port = port or free_port()
        self.uri = "http://127.0.0.1:%d/" % self.port
        self.env = ros_env(self.uri, self.home)
        self.process: Optional[subprocess.Popen] = None

    def start(self, timeout: float = 30.0) -> "RosMaster":
        self.process = subprocess.Popen(
            ["rosmaster", "--core", "-p", str(self.port)], env=self.env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        if not wait_for(lambda: master_answers(self.uri), timeout):
            self.stop()
            raise RuntimeError("rosmaster on port %d did not answer" % self.port)
        return self

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()

    def __enter__(self) -> "RosMaster":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
