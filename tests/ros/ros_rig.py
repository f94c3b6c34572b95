"""Test helpers for the ROS tests: a real rosmaster on a free port, and subprocesses
(the fake PR2, the bridge, run-hardware) that find it through ROS_MASTER_URI.

Every wait is for a condition (the master answers, a topic appears), never for a
duration; each has a generous bound so a loaded 2-core machine still passes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import xmlrpc.client
from contextlib import contextmanager
from pathlib import Path

from drake_phri.hardware.ros import master
from drake_phri.hardware.ros.bridge_checks import master_answers, master_proxy  # noqa: F401
from drake_phri.hardware.ros.master import RosMaster, free_port  # noqa: F401 (for the tests)
from drake_phri.hardware.ros.rosenv import ros_available

REPO = Path(__file__).resolve().parents[2]
ROS_OK = ros_available()


def wait_for(condition, timeout: float, interval: float = 0.02) -> bool:
    """Polls until condition() holds; False after `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return bool(condition())


def topic_types(uri: str) -> dict[str, str]:
    """{topic: type} of every published topic the master knows."""
    try:
        code, _, types = master_proxy(uri).getTopicTypes("/drake_phri_test")
    except (OSError, xmlrpc.client.Error):
        return {}
    return dict(types) if code == 1 else {}


def ros_env(uri: str, home: Path) -> dict:
    """The ROS environment for a test's subprocesses, with this checkout importable."""
    env = master.ros_env(uri, str(home))
    env.update(DRAKE_ALLOW_NETWORK="lcm:meshcat", PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]))
    return env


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
