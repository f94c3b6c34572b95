"""BagRecorder: a real rosbag from several writer threads, `.active` until closed, and a
killed writer's `.active` that `rosbag reindex` repairs. No ROS master needed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from drake_phri.hardware.ros.bag_recorder import BagRecorder, topic_counts
from drake_phri.hardware.ros.rosenv import ensure_rospy, subprocess_env

ensure_rospy()
import genpy  # noqa: E402
import rosbag  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000.0  # s, Unix time of the first stamp


def _read(path: Path) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = {}
    with rosbag.Bag(str(path)) as bag:
        for topic, msg, t in bag.read_messages():
            out.setdefault(topic, []).append((t.to_nsec(), msg))
    return out


def test_writes_from_several_threads_read_back_with_their_counts_and_stamps(tmp_path):
    path = tmp_path / "run.bag"
    recorder = BagRecorder(str(path))
    assert Path(recorder.active_path).is_file() and not path.exists()
    per_thread, threads = 300, 4
    start = threading.Barrier(threads)

    def writer(i: int) -> None:
        start.wait()
        for k in range(per_thread):
            stamp = genpy.Time.from_sec(T0 + i + k * 1e-3)
            recorder.write(f"/thread{i}", Float64(data=i * 1000 + k), stamp)
            pose = PoseStamped()
            pose.header.seq, pose.pose.position.x = k, float(i)
            recorder.write("/shared", pose, T0 + 10 + i + k * 1e-3)  # float s works too

    pool = [threading.Thread(target=writer, args=(i,)) for i in range(threads)]
    for t in pool:
        t.start()
    for t in pool:
        t.join()
    assert recorder.close() == str(path)
    assert path.is_file() and not Path(recorder.active_path).exists()
    expected = {f"/thread{i}": per_thread for i in range(threads)}
    expected["/shared"] = threads * per_thread
    assert recorder.counts == expected == topic_counts(str(path))
    bag = _read(path)
    for i in range(threads):
        stamps = [t for t, _ in bag[f"/thread{i}"]]
        want = [genpy.Time.from_sec(T0 + i + k * 1e-3).to_nsec() for k in range(per_thread)]
        assert stamps == want
        assert [m.data for _, m in bag[f"/thread{i}"]] == [i * 1000 + k for k in range(per_thread)]
    shared = sorted((m.pose.position.x, m.header.seq, t) for t, m in bag["/shared"])
    assert shared == sorted(
        (float(i), k, genpy.Time.from_sec(T0 + 10 + i + k * 1e-3).to_nsec())
        for i in range(threads)
        for k in range(per_thread)
    )


def test_close_is_idempotent_and_a_write_after_it_is_ignored(tmp_path):
    path = tmp_path / "a.bag"
    with BagRecorder(str(path)) as recorder:
        before = time.time()
        recorder.write("/s", String(data="now"))  # stamp = now (no rospy clock here)
        after = time.time()
    assert recorder.close() == str(path) and recorder.closed
    recorder.write("/s", String(data="late"))
    assert recorder.ignored == 1 and recorder.counts == {"/s": 1}
    ((t, msg),) = _read(path)["/s"]
    assert msg.data == "now" and before - 1e-6 <= t * 1e-9 <= after + 1e-6


def test_a_bad_message_or_a_second_type_is_refused_and_the_bag_stays_whole(tmp_path):
    path = tmp_path / "b.bag"
    recorder = BagRecorder(str(path))
    recorder.write("/x", Float64(data=1.0), T0)
    with pytest.raises(ValueError, match=r"topic /x: a std_msgs/String after std_msgs/Float64"):
        recorder.write("/x", String(data="no"), T0)
    with pytest.raises(ValueError, match=r"topic /y: the std_msgs/Float64 cannot be serial"):
        recorder.write("/y", Float64(data="not a float"), T0)
    with pytest.raises(ValueError, match=r"topic /z: .* is not a ROS message"):
        recorder.write("/z", 3.0, T0)
    with pytest.raises(ValueError, match=r"stamp must be a finite time"):
        recorder.write("/x", Float64(data=2.0), float("nan"))
    recorder.write("/x", Float64(data=3.0), T0 + 1)
    recorder.close()
    assert [m.data for _, m in _read(path)["/x"]] == [1.0, 3.0]
    with pytest.raises(ValueError, match="does not exist"):
        BagRecorder(str(tmp_path / "no_such_folder" / "c.bag"))


KILLED_WRITER = """
import os, sys
from drake_phri.hardware.ros.bag_recorder import BagRecorder
from drake_phri.hardware.ros.rosenv import ensure_rospy
ensure_rospy()
from std_msgs.msg import Float64
recorder = BagRecorder(sys.argv[1], flush_interval=0.0)
for k in range(50):
    recorder.write("/k", Float64(data=k), 1700000000.0 + k)
print("written", flush=True)
os._exit(0)  # killed: no close(), no atexit
"""


def _reindex(active: Path) -> None:
    """`rosbag reindex` (the ROS tool where it is installed, else its Python API)."""
    tool = shutil.which("rosbag")
    if tool:
        subprocess.run([tool, "reindex", str(active)], check=True, capture_output=True,
                       env=subprocess_env(), timeout=60)  # fmt: skip
        return
    with rosbag.Bag(str(active), "a", allow_unindexed=True) as bag:
        for _ in bag.reindex():
            pass


def test_a_killed_writer_leaves_an_active_file_that_reindex_repairs(tmp_path):
    path = tmp_path / "killed.bag"
    script = tmp_path / "writer.py"
    script.write_text(textwrap.dedent(KILLED_WRITER))
    env = subprocess_env(dict(os.environ, PYTHONPATH=str(REPO)))
    done = subprocess.run([sys.executable, str(script), str(path)], env=env,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0 and "written" in done.stdout, done.stderr
    active = tmp_path / "killed.bag.active"
    assert active.is_file() and not path.exists()
    with pytest.raises(rosbag.ROSBagUnindexedException):
        rosbag.Bag(str(active))
    _reindex(active)
    repaired = _read(active)["/k"]
    assert [m.data for _, m in repaired] == [float(k) for k in range(50)]
    assert [t for t, _ in repaired] == [int((1_700_000_000 + k) * 1e9) for k in range(50)]
