"""Test helpers for the ROS tests: a real rosmaster on a free port, and subprocesses
(the fake PR2, the bridge, run-hardware) that find it through ROS_MASTER_URI.

Every wait is for a condition (the master answers, a topic appears), never for a
duration; each has a generous bound so a loaded 2-core machine still passes.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from contextlib import contextmanager
from pathlib import Path

from drake_phri.hardware.ros.rosenv import ros_available, subprocess_env

REPO = Path(__file__).resolve().parents[2]
ROS_OK = ros_available()


def free_port() -> int:
    """A TCP port nothing listens on now (never ROS's fixed 11311)."""
    while True:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port != 11311:
            return port


def wait_for(condition, timeout: float, interval: float = 0.02) -> bool:
    """Polls until condition() holds; False after `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return bool(condition())


def master_answers(uri: str) -> bool:
    try:
        code, _, _ = xmlrpc.client.ServerProxy(uri).getPid("/drake_phri_test")
    except (OSError, xmlrpc.client.Error):
        return False
    return code == 1


def topic_types(uri: str) -> dict[str, str]:
    """{topic: type} of every published topic the master knows."""
    try:
        code, _, types = xmlrpc.client.ServerProxy(uri).getTopicTypes("/drake_phri_test")
    except (OSError, xmlrpc.client.Error):
        return {}
    return dict(types) if code == 1 else {}


def ros_env(uri: str, home: Path) -> dict:
    env = subprocess_env()
    env.update(
        ROS_MASTER_URI=uri,
        ROS_IP="127.0.0.1",
        ROS_HOME=str(home),
        ROS_LOG_DIR=str(home / "log"),
        DRAKE_ALLOW_NETWORK="lcm:meshcat",
        PYTHONUNBUFFERED="1",
        PYTHONPATH=os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]),
    )
    env.pop("ROS_HOSTNAME", None)
    return env


class RosMaster:
    """A rosmaster process on a free port; stop() kills it (also mid-test)."""

    def __init__(self, home: Path):
        self.home = home
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}/"
        self.env = ros_env(self.uri, home)
        self.process: subprocess.Popen | None = None

    def start(self) -> RosMaster:
        self.process = subprocess.Popen(
            ["rosmaster", "--core", "-p", str(self.port)],
            env=self.env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        if not wait_for(lambda: master_answers(self.uri), 30.0):
            self.stop()
            raise RuntimeError(f"rosmaster on port {self.port} did not answer")
        return self

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()


def python_module(module: str, *args: str, env: dict, **kwargs) -> subprocess.Popen:
    """`python -m module args` with the ROS environment, its own process group."""
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **kwargs,
    )


def stop(process: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 30.0):
    """Signals the process (its group) and waits; SIGKILL if it does not end. Returns
    (returncode, stdout, stderr)."""
    if process.poll() is None:
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            pass
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
    return process.returncode, out, err


@contextmanager
def running(process: subprocess.Popen):
    """Yields the process; stops it (SIGTERM, then SIGKILL) however the block ends."""
    try:
        yield process
    finally:
        stop(process)
