"""A run-hardware log (decision_log.py) as a ROS bag, for lab tools (rqt_bag,
PlotJuggler), and back.

Each decision row k becomes four std_msgs/Float64MultiArray messages, stamped at the
row's wall-clock time meta["wall_start"] + wall_time[k] (Unix time); the layout's one
dimension names the entries in its label:
  /drake_phri/state     the SensorimotorState s (x,z,theta,delta_d,d,d_dot,tau)
  /drake_phri/action    the controller's decision (x_dot,z_dot,theta_dot)
  /drake_phri/command   what the SafetyFilter let through (x_dot,z_dot,theta_dot)
  /drake_phri/decision  t,wall_time,safety_status,status_age (wall_time exact, as logged)
Each event is a std_msgs/String (its JSON) on /drake_phri/events, stamped at its
wall_time (an event without one: the last row at or before its t), the stamps made
non-decreasing so the bag keeps the log's order. The log's meta goes once on
/drake_phri/meta, stamped at wall_start: a String, the JSON
  {"format": "drake_phri-run-log", "version": 1, "rows": N, "events": M, "meta": {...}}
(meta without its events). `append=True` adds these topics to an existing bag (the
bridge's bag of the same ROS run). Every write goes to a temporary file in the bag's
folder (append: a copy of the bag), renamed onto the bag when complete.

`load_run_log_bag` returns what `load_hardware_log` returns for the log: the arrays t,
wall_time, states, actions, commands, safety_status, status_age and the meta with its
events, so training learns from the bag as from the .npz; the forward model's arrays
(predicted_mean, predicted_std, partner_changed, miss_share) are not carried: nan.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from drake_phri.hardware.decision_log import load_hardware_log, with_prediction_arrays
from drake_phri.learning.artifacts import ArtifactError
from drake_phri.learning.vectors import ACTION_NAMES, STATE_NAMES

FORMAT = "drake_phri-run-log"
VERSION = 1
META_TOPIC = "/drake_phri/meta"
EVENTS_TOPIC = "/drake_phri/events"
_DECISION = ("t", "wall_time", "safety_status", "status_age")
# topic -> (the arrays whose row k it carries, the labels of its entries)
ROW_TOPICS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "/drake_phri/state": (("states",), STATE_NAMES),
    "/drake_phri/action": (("actions",), ACTION_NAMES),
    "/drake_phri/command": (("commands",), ACTION_NAMES),
    "/drake_phri/decision": (_DECISION, _DECISION),
}
TOPICS = (META_TOPIC, *ROW_TOPICS, EVENTS_TOPIC)


class RunLogBagError(ArtifactError):
    """A bag cannot be written or read as a run log; the message names the file."""


def _ros(where: Path):
    """(rosbag, std_msgs.msg), or RunLogBagError naming `where`."""
    from drake_phri.hardware.ros.rosenv import RosUnavailable, ensure_rospy

    try:
        ensure_rospy()
        import rosbag
        import std_msgs.msg
    except (RosUnavailable, ImportError) as err:
        raise RunLogBagError(f"{where}: a ROS bag needs ROS 1's rosbag here: {err}") from None
    return rosbag, std_msgs.msg


def _time(seconds: float):
    """genpy.Time of Unix time `seconds`, to the nearest ns."""
    import genpy

    secs = math.floor(seconds)
    nsecs = int(round((seconds - secs) * 1e9))
    if nsecs >= 1_000_000_000:
        secs, nsecs = secs + 1, nsecs - 1_000_000_000
    return genpy.Time(int(secs), nsecs)


def row_stamps(arrays: dict[str, np.ndarray], meta: dict) -> np.ndarray:
    """(N,) Unix times (s) of the rows: meta["wall_start"] + wall_time."""
    return float(meta["wall_start"]) + np.asarray(arrays["wall_time"], dtype=float)


def _vector(msgs, values, labels: tuple[str, ...]):
    dim = msgs.MultiArrayDimension(label=",".join(labels), size=len(labels), stride=len(labels))
    return msgs.Float64MultiArray(
        layout=msgs.MultiArrayLayout(dim=[dim], data_offset=0),
        data=[float(v) for v in values],
    )


def _event_stamps(arrays: dict[str, np.ndarray], meta: dict, wall_start: float) -> list[float]:
    out, last = [], wall_start
    t, wall = np.asarray(arrays["t"], dtype=float), np.asarray(arrays["wall_time"], dtype=float)
    for event in meta.get("events", []):
        w = event.get("wall_time")
        if not (isinstance(w, (int, float)) and math.isfinite(w)):
            try:
                at = float(event.get("t", math.inf))
            except (TypeError, ValueError):
                at = math.inf
            before = np.flatnonzero(t <= at)
            w = float(wall[before[-1]]) if len(before) else 0.0
        last = max(last, wall_start + float(w))
        out.append(last)
    return out


def run_log_messages(arrays: dict[str, np.ndarray], meta: dict, source: Path) -> list:
    """[(genpy.Time, topic, message)] of a run log, in time order (the meta first)."""
    _, msgs = _ros(source)
    wall_start = meta.get("wall_start")
    if not (isinstance(wall_start, (int, float)) and math.isfinite(wall_start)):
        raise RunLogBagError(f"{source}: the log's meta has no wall_start (Unix time)")
    events = list(meta.get("events", []))
    plain = {k: v for k, v in meta.items() if k != "events"}
    header = {"format": FORMAT, "version": VERSION, "rows": len(arrays["t"])}
    try:
        text = json.dumps({**header, "events": len(events), "meta": plain}, allow_nan=False)
        texts = [json.dumps(e, allow_nan=False) for e in events]
    except (TypeError, ValueError) as err:
        raise RunLogBagError(f"{source}: the log's meta is not JSON ({err})") from None
    out = [(float(wall_start), 0, META_TOPIC, msgs.String(data=text))]
    for k, stamp in enumerate(row_stamps(arrays, meta)):
        for topic, (names, labels) in ROW_TOPICS.items():
            values = np.concatenate([np.ravel(arrays[n][k]) for n in names])
            out.append((float(stamp), len(out), topic, _vector(msgs, values, labels)))
    for stamp, text in zip(_event_stamps(arrays, meta, float(wall_start)), texts, strict=True):
        out.append((stamp, len(out), EVENTS_TOPIC, msgs.String(data=text)))
    out.sort(key=lambda m: (m[0], m[1]))
    return [(_time(stamp), topic, msg) for stamp, _, topic, msg in out]


def _open(rosbag, path: Path, mode: str, name: Path):
    try:
        return rosbag.Bag(str(path), mode)
    except rosbag.ROSBagUnindexedException:
        raise RunLogBagError(
            f"{name}: the bag is unindexed (a recording that did not close): run "
            f"`rosbag reindex {name}` first"
        ) from None
    except (rosbag.ROSBagException, OSError, ValueError) as err:
        raise RunLogBagError(f"{name}: not a readable ROS bag ({err})") from None


def _topics(bag) -> dict:
    return dict(bag.get_type_and_topic_info().topics)


def write_run_log_bag(log_path: str | Path, bag_path: str | Path, append: bool = False) -> Path:
    """Writes the run log `log_path` (.npz, or the .jsonl of a crashed run) as the bag
    `bag_path` (see the module docstring); append=True adds its topics to the existing
    bag. Atomic. Returns bag_path. Raises ArtifactError (RunLogBagError for the bag)."""
    log_path, bag_path = Path(log_path), Path(bag_path)
    arrays, meta = load_hardware_log(log_path)
    messages = run_log_messages(arrays, meta, log_path)
    rosbag, _ = _ros(bag_path)
    if append and not bag_path.is_file():
        raise RunLogBagError(f"{bag_path}: no bag to append to")
    if bag_path.is_dir():
        raise RunLogBagError(f"{bag_path}: is a folder, a bag file name is needed")
    tmp = bag_path.with_name(f".{bag_path.name}.{os.getpid()}.tmp")
    try:
        if append:
            shutil.copyfile(bag_path, tmp)
        bag = _open(rosbag, tmp, "a" if append else "w", bag_path)
        try:
            held = _topics(bag) if append else {}
            there = [topic for topic in TOPICS if topic in held]
            if there:
                raise RunLogBagError(
                    f"{bag_path}: already holds {there[0]}: a run log was added to it before"
                )
            for stamp, topic, msg in messages:
                bag.write(topic, msg, stamp)
        finally:
            bag.close()
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, bag_path)
    except OSError as err:
        raise RunLogBagError(f"{bag_path}: cannot be written ({err})") from None
    finally:
        tmp.unlink(missing_ok=True)
    return bag_path


def _read(bag, name: Path) -> dict[str, list]:
    """{topic: [(stamp_ns, msg)]} of the run-log topics; checks the meta's format."""
    topics = _topics(bag)
    if META_TOPIC not in topics:
        raise RunLogBagError(
            f"{name}: no topic {META_TOPIC}: not a drake_phri run log bag "
            "(drake-phri log-to-bag writes one)"
        )
    found: dict[str, list] = {topic: [] for topic in TOPICS}
    for topic, msg, t in bag.read_messages(topics=[t for t in TOPICS if t in topics]):
        found[topic].append((t.to_nsec(), msg))
    return found


def _header(found: dict[str, list], name: Path) -> dict:
    if len(found[META_TOPIC]) != 1:
        raise RunLogBagError(f"{name}: {META_TOPIC}: {len(found[META_TOPIC])} messages, not 1")
    try:
        header = json.loads(found[META_TOPIC][0][1].data)
    except (AttributeError, json.JSONDecodeError) as err:
        raise RunLogBagError(f"{name}: {META_TOPIC}: not the run log's JSON ({err})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise RunLogBagError(f"{name}: {META_TOPIC}: not a {FORMAT} record")
    if header.get("version") != VERSION:
        raise RunLogBagError(
            f"{name}: {META_TOPIC}: version {header.get('version')}, this reader knows {VERSION}"
        )
    for key in ("rows", "events"):
        if not (isinstance(header.get(key), int) and header[key] >= 0):
            raise RunLogBagError(f"{name}: {META_TOPIC}: '{key}' must be a count")
    if not isinstance(header.get("meta"), dict):
        raise RunLogBagError(f"{name}: {META_TOPIC}: 'meta' must be a mapping")
    return header


def _rows(found: dict[str, list], rows: int, name: Path) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    stamps = None
    for topic, (names, labels) in ROW_TOPICS.items():
        entries = found[topic]
        if len(entries) != rows:
            missing = "missing" if not entries else f"{len(entries)} messages"
            raise RunLogBagError(f"{name}: topic {topic}: {missing}, the meta says {rows} rows")
        data = np.zeros((rows, len(labels)))
        for k, (_, msg) in enumerate(entries):
            dims = getattr(getattr(msg, "layout", None), "dim", None) or [None]
            if getattr(dims[0], "label", None) != ",".join(labels) or len(msg.data) != len(labels):
                raise RunLogBagError(
                    f"{name}: topic {topic}: message {k} is not a Float64MultiArray of "
                    f"{','.join(labels)}"
                )
            data[k] = msg.data
        times = np.array([t for t, _ in entries], dtype=np.int64)
        if stamps is not None and not np.array_equal(times, stamps):
            raise RunLogBagError(f"{name}: topic {topic}: its stamps are not the rows' stamps")
        stamps = times
        if len(names) == 1:
            arrays[names[0]] = data
        else:
            arrays.update({n: data[:, i].copy() for i, n in enumerate(names)})
    return with_prediction_arrays({
        n: arrays[n]
        for n in ("t", "wall_time", "states", "actions", "commands", "safety_status", "status_age")
    })  # load_hardware_log's order; the forward model's arrays are not in the bag: nan


def load_run_log_bag(bag_path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta) of a bag holding a run log, as load_hardware_log gives them for
    the log itself. Raises RunLogBagError naming the bag (and the topic)."""
    bag_path = Path(bag_path)
    if not bag_path.is_file():
        raise RunLogBagError(f"{bag_path}: bag file not found")
    rosbag, _ = _ros(bag_path)
    bag = _open(rosbag, bag_path, "r", bag_path)
    try:
        found = _read(bag, bag_path)
    except (rosbag.ROSBagException, OSError) as err:
        raise RunLogBagError(f"{bag_path}: not a readable ROS bag ({err})") from None
    finally:
        bag.close()
    header = _header(found, bag_path)
    arrays = _rows(found, header["rows"], bag_path)
    events = []
    for k, (_, msg) in enumerate(found[EVENTS_TOPIC]):
        try:
            events.append(json.loads(msg.data))
        except (AttributeError, json.JSONDecodeError):
            raise RunLogBagError(f"{bag_path}: {EVENTS_TOPIC}: message {k} is not JSON") from None
    if len(events) != header.get("events"):
        raise RunLogBagError(
            f"{bag_path}: {EVENTS_TOPIC}: {len(events)} messages, the meta says "
            f"{header.get('events')}"
        )
    return arrays, {**header["meta"], "events": events}


def topic_summary(bag_path: str | Path) -> str:
    """ "N messages: /drake_phri/state 10, ..." of a bag's run-log topics (rosbag's index)."""
    bag_path = Path(bag_path)
    rosbag, _ = _ros(bag_path)
    bag = _open(rosbag, bag_path, "r", bag_path)
    try:
        topics, total = _topics(bag), bag.get_message_count()
    finally:
        bag.close()
    counts = ", ".join(f"{t} {topics[t].message_count}" for t in TOPICS if t in topics)
    return f"{total} messages; {counts}"


def is_bag(path: str | Path) -> bool:
    """A ROS bag by its name: .bag, or rosbag record's .bag.active / .active."""
    name = Path(path).name
    return name.endswith(".bag") or name.endswith(".active")


def load_run_log(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta) of a run log: a run-hardware .npz (or its crashed run's .jsonl),
    or a ROS run's bag that holds the run log (`is_bag`). Raises ArtifactError."""
    return load_run_log_bag(path) if is_bag(path) else load_hardware_log(path)
