"""`python -m drake_phri.hardware.ros.run_bridge`: the ROS bridge's command.

run-hardware starts it for a `transport: !Ros1Transport` scenario and stops it at the
end (drake_phri/hardware/ros_side.py builds its command line from the scenario), under
transport.python where ROS's Python is not run-hardware's (Noetic's 3.8; docs/pr2.md).
The start-up checks run first (bridge_checks.py: each failure is one line on stderr
and its own exit status), then a `{"ready": ...}` line on stdout, then the bridge runs
until SIGINT or SIGTERM (exit 0: it stops publishing at once, and the JT controller
holds its last setpoint) or until its parent process (--parent-pid) is gone.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from typing import List, Optional

from drake_phri.hardware.ros import bridge_checks as checks
from drake_phri.hardware.ros.bridge import BridgeConfig, RosBridge
from drake_phri.hardware.ros.bridge_events import Events
from drake_phri.hardware.ros.topic_map import TopicMapError, load_topic_map, topic_map_dict


def parser() -> argparse.ArgumentParser:
    """The bridge's options: run-hardware gives each from the scenario."""
    p = argparse.ArgumentParser(prog="drake_phri.hardware.ros.run_bridge",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--topic-map", default=None, help="topic map YAML (default: stock PR2)")
    p.add_argument("--lcm-url", required=True, help="udpm://GROUP:PORT?ttl=0 to run-hardware")
    for name in ("command", "status", "wrench", "ball"):
        p.add_argument(f"--{name}-channel", required=True, help="the scenario's lcm channel")
    p.add_argument("--max-velocity", type=float, nargs=3, required=True,
                   help="xi (m/s, m/s, rad/s)")
    for name, unit in (("command_timeout", "s"), ("status_timeout", "s"),
                       ("status_rate", "Hz"), ("ball_period", "s"), ("plank_length", "m")):
        p.add_argument(f"--{name.replace('_', '-')}", type=float, required=True, help=unit)
    p.add_argument("--bag", default="", help="record every message in and out to this bag")
    p.add_argument("--start-timeout", type=float, required=True,
                   help="s for each start-up check (the master, topics, controller, tf)")
    p.add_argument("--parent-pid", type=int, default=0, help="exit when this process is gone")
    return p


def _config(args: argparse.Namespace) -> BridgeConfig:
    values = [args.command_timeout, args.status_timeout, args.status_rate, args.ball_period,
              args.plank_length, args.start_timeout] + list(args.max_velocity)
    if not all(v > 0 for v in values):
        raise ValueError("timeouts, rates, periods, --plank-length and --max-velocity must "
                         "be > 0")
    return BridgeConfig(
        lcm_url=args.lcm_url, command_channel=args.command_channel,
        status_channel=args.status_channel, wrench_channel=args.wrench_channel,
        ball_channel=args.ball_channel, max_velocity=tuple(args.max_velocity),
        command_timeout=args.command_timeout, status_timeout=args.status_timeout,
        status_rate=args.status_rate, ball_period=args.ball_period,
        plank_length=args.plank_length, master_uri=os.environ.get("ROS_MASTER_URI", ""),
        bag=args.bag, parent_pid=args.parent_pid)


def _at_rest_forces(bridge: RosBridge, seconds: float) -> List[float]:
    """The downward force (N, along base -Z) of every wrench during `seconds` s at rest
    (nothing is sent meanwhile): the load in S rotated into base_link with the tool
    frame's measured orientation, so a wrong frame or sign shows, as |f| would not."""
    import numpy as np
    import rospy

    from drake_phri.hardware.ros import frames

    forces: List[float] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.02)
        samples = bridge.take_wrenches()
        if not samples:
            continue
        r = bridge.buffer.lookup_transform(bridge.topics.pose.base_frame,
                                           bridge.topics.pose.tool_frame,
                                           rospy.Time(0)).transform.rotation
        R = frames.quaternion_matrix([r.x, r.y, r.z, r.w])
        forces.extend(float(-(R @ np.asarray(s[1][3:]))[2]) for s in samples)
    return forces


def start(args: argparse.Namespace, events: Events) -> RosBridge:
    """The checks in order, then the bridge (not yet running). Raises StartupError."""
    try:
        topics = load_topic_map(args.topic_map)
        config = _config(args)
    except (TopicMapError, ValueError) as err:
        raise checks.StartupError(checks.EXIT_BAD_INPUT, str(err)) from None
    if topics.command.frame != topics.pose.base_frame:
        raise checks.StartupError(checks.EXIT_BAD_INPUT, "command.frame must be pose.base_frame"
                                  f" ('{topics.pose.base_frame}'), got '{topics.command.frame}'")
    try:
        import lcm

        bus = lcm.LCM(config.lcm_url)
    except (ImportError, OSError, RuntimeError) as err:
        raise checks.StartupError(checks.EXIT_NO_LCM, f"LCM {config.lcm_url} did not open "
                                  f"({err})") from None
    checks.check_master(config.master_uri, args.start_timeout)
    checks.check_topics(config.master_uri, topics, args.start_timeout)
    import rospy
    import tf2_ros

    rospy.init_node("drake_phri_bridge", anonymous=True, disable_signals=True)
    checks.check_controller(topics, args.start_timeout)
    buffer = tf2_ros.Buffer()
    listener = tf2_ros.TransformListener(buffer)
    checks.check_frames(buffer, topics, args.start_timeout)
    bridge = RosBridge(config, topics, bus, buffer, events, listener)
    try:
        checks.check_at_rest(_at_rest_forces(bridge, topics.wrench.rest_time), topics)
    except checks.StartupError:
        bridge.stop()
        raise
    events.line({"ready": {"topics": topic_map_dict(topics), "master": config.master_uri,
                           "lcm_url": config.lcm_url, "bag": config.bag}})
    return bridge


def main(argv: Optional[List[str]] = None) -> int:
    from drake_phri.hardware.ros.rosenv import RosUnavailable, ensure_rospy

    args = parser().parse_args(argv)
    prog = "ros bridge"
    try:
        ensure_rospy()
    except RosUnavailable as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return checks.EXIT_BAD_INPUT
    events = Events()
    stopping = {"signal": 0}

    def on_signal(signum, frame):
        stopping["signal"] = signum
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        bridge = start(args, events)
    except checks.StartupError as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return err.code
    except KeyboardInterrupt:
        print(f"{prog}: interrupted during the start-up checks; nothing was sent",
              file=sys.stderr)
        return 0
    signal.signal(signal.SIGTERM, lambda s, f: bridge.stopping.set())
    signal.signal(signal.SIGINT, lambda s, f: bridge.stopping.set())
    print(f"{prog}: ready; streaming setpoints on {bridge.topics.command.topic} while "
          "run-hardware sends twists", file=sys.stderr, flush=True)
    try:
        bridge.run()
    finally:
        bridge.stop()
        import rospy

        rospy.signal_shutdown("bridge stopped")
    print(f"{prog}: stopped, nothing more is published (sent {bridge.sent}; events "
          f"{events.counts})", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
