"""The bridge's start-up checks, before anything is sent to the robot.

Each failure is a StartupError: one line saying what is wrong and what to do, and its
own exit code (the bridge's, and run-hardware's when it started the bridge):

| code | check |
|---|---|
| 20 | the ROS master answers at ROS_MASTER_URI |
| 21 | every topic is there: the wrench and the ball published, the command subscribed |
| 22 | each of them has the topic map's message type |
| 23 | the Cartesian controller is running (pr2_controller_manager's list_controllers) |
| 24 | tf knows the base -> tool transform and the F/T frame |
| 25 | the wrench at rest pulls the wrist down with the plank's weight (wrench.rest_*) |
| 26 | the LCM bus to run-hardware opens |
"""

from __future__ import annotations

import socket
import time
import xmlrpc.client
from typing import Callable, Dict, List, Tuple

from drake_phri.hardware.ros.topic_map import TopicMap

EXIT_BAD_INPUT = 2
EXIT_NO_MASTER = 20
EXIT_NO_TOPIC = 21
EXIT_WRONG_TYPE = 22
EXIT_NO_CONTROLLER = 23
EXIT_NO_TF = 24
EXIT_AT_REST = 25
EXIT_NO_LCM = 26
XMLRPC_TIMEOUT = 1.0  # s, one master call


class StartupError(RuntimeError):
    """A start-up check failed: `code` is the exit status."""

    def __init__(self, code: int, line: str):
        super().__init__(line)
        self.code = code


class _TimeoutTransport(xmlrpc.client.Transport):
    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = XMLRPC_TIMEOUT
        return connection


def master_proxy(uri: str) -> xmlrpc.client.ServerProxy:
    """The master's XML-RPC API with a bounded call time (rospy's own has none)."""
    return xmlrpc.client.ServerProxy(uri, transport=_TimeoutTransport())


def master_answers(uri: str, caller: str = "/drake_phri_bridge") -> bool:
    try:
        code, _, _ = master_proxy(uri).getPid(caller)
    except (OSError, socket.timeout, xmlrpc.client.Error):
        return False
    return code == 1


def wait_for(condition: Callable[[], bool], timeout: float, interval: float = 0.05) -> bool:
    """Polls until condition() holds; False after `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        if condition():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(interval)


def check_master(uri: str, timeout: float) -> None:
    if not uri:
        raise StartupError(EXIT_NO_MASTER, "ROS_MASTER_URI is not set (the robot's master, "
                           "e.g. http://pr2c1:11311/)")
    if not wait_for(lambda: master_answers(uri), timeout):
        raise StartupError(EXIT_NO_MASTER, f"no ROS master answers at {uri} within "
                           f"{timeout:g} s (is roscore up; ROS_MASTER_URI and ROS_IP right?)")


def _graph(uri: str) -> Tuple[Dict[str, List[str]], Dict[str, List[str]], Dict[str, str]]:
    proxy = master_proxy(uri)
    _, _, (publishers, subscribers, _) = proxy.getSystemState("/drake_phri_bridge")
    _, _, types = proxy.getTopicTypes("/drake_phri_bridge")
    return dict(publishers), dict(subscribers), dict(types)


def check_topics(uri: str, topics: TopicMap, timeout: float) -> None:
    """The wrench and ball topics have a publisher, the command topic a subscriber (the
    controller), each of the map's type; waits up to `timeout` s for them to appear."""
    wanted = [
        ("wrench", topics.wrench.topic, topics.wrench.type, "published", "the F/T driver"),
        ("ball", topics.ball.topic, topics.ball.type, "published", "the ball tracker"),
        ("command", topics.command.topic, topics.command.type, "subscribed",
         f"the {topics.controller.name} controller"),
    ]

    def missing() -> List[Tuple[str, str, str, str, str]]:
        try:
            publishers, subscribers, _ = _graph(uri)
        except (OSError, socket.timeout, xmlrpc.client.Error):
            return wanted
        return [w for w in wanted
                if not (publishers if w[3] == "published" else subscribers).get(w[1])]

    if not wait_for(lambda: not missing(), timeout):
        section, topic, _, how, who = missing()[0]
        raise StartupError(EXIT_NO_TOPIC, f"topic {topic} ({section}.topic) is not {how} "
                           f"by anyone within {timeout:g} s: is {who} running?")
    _, _, types = _graph(uri)
    for section, topic, expected, _, _ in wanted:
        if types.get(topic) != expected:
            raise StartupError(EXIT_WRONG_TYPE, f"topic {topic} ({section}.topic) has type "
                               f"{types.get(topic)}, the bridge needs {expected}")


def check_controller(topics: TopicMap, timeout: float) -> None:
    """pr2_controller_manager lists the controller as running."""
    import rospy

    from drake_phri.hardware.ros.pr2_msgs import list_controllers_type

    service = topics.controller.list_service
    name = topics.controller.name
    try:
        rospy.wait_for_service(service, timeout=timeout)
        reply = rospy.ServiceProxy(service, list_controllers_type())()
    except (rospy.ROSException, rospy.ServiceException) as err:
        raise StartupError(EXIT_NO_CONTROLLER, f"service {service} (controller.list_service) "
                           f"did not answer within {timeout:g} s ({err}): is "
                           "pr2_controller_manager up?") from None
    states = dict(zip(reply.controllers, reply.state))  # noqa: B905 (no strict= in 3.8)
    if states.get(name) != "running":
        raise StartupError(EXIT_NO_CONTROLLER, f"controller {name} is "
                           f"{states.get(name, 'not loaded')}: start it with `roslaunch "
                           "pr2_controller_configuration pr2_jt_controllers.launch`")


def check_frames(buffer, topics: TopicMap, timeout: float) -> None:
    """tf knows base -> tool and tool -> F/T frame (the wrench's rotation into S)."""
    import rospy

    pairs = [(topics.pose.base_frame, topics.pose.tool_frame),
             (topics.pose.tool_frame, topics.wrench.frame)]
    for parent, child in pairs:
        try:
            buffer.lookup_transform(parent, child, rospy.Time(0), rospy.Duration(timeout))
        except Exception as err:  # noqa: BLE001 (tf2's lookup, connectivity, extrapolation)
            raise StartupError(EXIT_NO_TF, f"tf has no transform {parent} -> {child} within "
                               f"{timeout:g} s ({type(err).__name__}): is robot_state_"
                               "publisher up, and the F/T link in the robot's URDF?") from None


def check_at_rest(down_forces: List[float], topics: TopicMap) -> None:
    """The mean downward force at rest (N, base -Z) agrees with wrench.rest_force within
    wrench.rest_tolerance."""
    w = topics.wrench
    if not down_forces:
        raise StartupError(EXIT_AT_REST, f"no wrench on {w.topic} in {w.rest_time:g} s at rest")
    mean = sum(down_forces) / len(down_forces)
    if not abs(mean - w.rest_force) <= w.rest_tolerance:
        raise StartupError(EXIT_AT_REST, f"the wrench at rest pulls the wrist down with "
                           f"{mean:.1f} N, the plank should weigh on it {w.rest_force:g} +- "
                           f"{w.rest_tolerance:g} N (wrench.rest_force): is the plank in the "
                           "hand, the sensor zeroed without it, and wrench.frame/sign right?")
