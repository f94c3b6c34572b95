"""A rosbag of a ROS run, written as rosbag record writes one: to `<path>.active`,
renamed to `<path>` when closed.

The bridge (bridge.py) makes one BagRecorder with the run's bag path and calls
`write(topic, msg)` from its rospy callbacks (several threads) for every message it
receives, every PoseStamped setpoint it publishes and the ROS messages it builds of the
LCM side. The /tf stream is not recorded (a PR2 publishes hundreds of transforms at up
to 1 kHz): the bridge records the tool pose it looked up in tf, the one it sent on.

A killed process leaves `<path>.active` and never a half file under `<path>`. A write
that comes `flush_interval` s or more after the last flush ends the open chunk
(Bag.flush) and hands it to the OS, so `rosbag reindex <path>.active` recovers every
message up to the last flush (at a steady message rate, all but the last
flush_interval s). No Drake, Python 3.8 (rospy and rosbag only).
"""

from __future__ import annotations

import io
import math
import os
import threading
import time
from typing import Dict

from drake_phri.hardware.ros.rosenv import ensure_rospy

FLUSH_INTERVAL = 0.5  # s: the open chunk goes to the file at most this often


def _stamp(stamp):
    """A genpy.Time: `stamp` (a rospy/genpy Time or float s), None = now (ROS time when
    rospy's clock is initialised, e.g. /use_sim_time, else the wall clock)."""
    import genpy
    import rospy

    if stamp is None:
        if rospy.rostime.is_rostime_initialized():
            return rospy.Time.now()
        return genpy.Time.from_sec(time.time())
    if isinstance(stamp, genpy.Time):
        return stamp
    seconds = float(stamp)
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"stamp must be a finite time >= 0 s, got {stamp!r}")
    return genpy.Time.from_sec(seconds)


class BagRecorder:
    """Messages of several threads into one bag (see the module docstring).

    `counts` holds the messages written per topic; a write after close() is ignored
    (counted in `ignored`). A message that cannot be serialised, or a topic's second
    type, raises ValueError naming the topic and leaves the bag as it was. A failed
    file write (disk full) is kept in `error` and ends the recording: the later writes
    are ignored, close() leaves the `.active` file for rosbag reindex.
    """

    def __init__(self, path: str, flush_interval: float = FLUSH_INTERVAL):
        ensure_rospy()
        import rosbag

        if not flush_interval >= 0:
            raise ValueError("BagRecorder: flush_interval must be >= 0 s")
        self.path = str(path)
        self.active_path = self.path + ".active"
        folder = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(folder):
            raise ValueError(f"bag {self.path}: its folder {folder} does not exist")
        self._flush_interval = flush_interval
        self._lock = threading.Lock()
        self._counts = {}  # type: Dict[str, int]
        self._types = {}  # type: Dict[str, str]
        self.ignored = 0
        self.error = ""
        self._closed = False
        self._last_flush = time.monotonic()
        try:  # our own file object: flush() pushes its buffer to the OS
            self._file = open(self.active_path, "w+b")
        except OSError as err:
            raise ValueError(f"bag {self.active_path}: cannot be written ({err})") from None
        self._bag = rosbag.Bag(self._file, "w")

    @property
    def counts(self) -> Dict[str, int]:
        """Messages written per topic (a copy)."""
        with self._lock:
            return dict(self._counts)

    @property
    def closed(self) -> bool:
        return self._closed

    def write(self, topic: str, msg, stamp=None) -> None:
        """Adds `msg` on `topic`, at `stamp` (its receive time: rospy.Time or float s;
        None = now). Thread-safe; ignored once the recorder is closed."""
        if self._closed:
            with self._lock:
                self.ignored += 1
            return
        t = _stamp(stamp)
        msg_type = getattr(msg, "_type", None)
        if not topic or not isinstance(topic, str):
            raise ValueError(f"bag {self.path}: bad topic name {topic!r}")
        if msg_type is None:
            raise ValueError(f"bag {self.path}: topic {topic}: {msg!r} is not a ROS message")
        buffer = io.BytesIO()
        try:  # before the bag is touched: rosbag indexes a message before serialising it
            msg.serialize(buffer)
        except Exception as err:  # noqa: BLE001 (genpy raises SerializationError, struct, ...)
            raise ValueError(
                f"bag {self.path}: topic {topic}: the {msg_type} cannot be serialised ({err})"
            ) from None
        raw = (msg_type, buffer.getvalue(), msg._md5sum, type(msg))
        with self._lock:
            if self._closed or self.error:
                self.ignored += 1
                return
            known = self._types.setdefault(topic, msg_type)
            if known != msg_type:
                raise ValueError(
                    f"bag {self.path}: topic {topic}: a {msg_type} after {known} messages "
                    "(one type per topic)"
                )
            try:
                self._bag.write(topic, raw, t, raw=True)
                self._counts[topic] = self._counts.get(topic, 0) + 1
                now = time.monotonic()
                if now - self._last_flush >= self._flush_interval:
                    self._bag.flush()  # ends the open chunk ...
                    self._file.flush()  # ... and hands it to the OS: a kill keeps it
                    self._last_flush = now
            except OSError as err:
                self.error = f"{type(err).__name__}: {err}"
                raise

    def close(self) -> str:
        """Ends the bag: writes its index, renames `.active` to the final path; returns
        the final path. Idempotent. After a write error the `.active` file stays (rosbag
        reindex repairs it) and OSError is raised, by every call."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._finish()
            if self.error:
                raise OSError(
                    f"bag {self.path}: recording stopped ({self.error}); "
                    f"`rosbag reindex {self.active_path}` recovers what was written"
                )
            return self.path

    def _finish(self) -> None:
        """Closes the bag and renames it (the caller holds the lock)."""
        if self.error:
            try:
                self._bag.close()  # what it can still write; reindex repairs the rest
            except Exception:  # noqa: BLE001 (the file already failed)
                pass
            return
        try:
            self._bag.close()
            with open(self.active_path, "rb") as f:
                os.fsync(f.fileno())
            os.replace(self.active_path, self.path)
        except OSError as err:
            self.error = self.error or f"{type(err).__name__}: {err}"
            return
        _fsync_folder(self.path)

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _fsync_folder(path: str) -> None:
    """The rename survives a power cut (where the OS allows a folder fsync)."""
    try:
        fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def topic_counts(path: str) -> Dict[str, int]:
    """{topic: messages} of a closed bag (rosbag's index)."""
    ensure_rospy()
    import rosbag

    with rosbag.Bag(path) as bag:
        info = bag.get_type_and_topic_info()
    return {topic: int(t.message_count) for topic, t in info.topics.items()}
