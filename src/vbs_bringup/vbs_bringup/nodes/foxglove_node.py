"""Foxglove node: the live graph in the Foxglove app, over a Foxglove WebSocket server
(``foxglove-sdk``), with no re-encoding.

- Every graph topic (polled like the recorder does; hidden ones only with
  ``include_hidden``) is a channel: ``pkg/msg/Type`` with the recorder's ros2msg schema text,
  message encoding ``cdr``. A topic is subscribed (``raw=True``: the CDR bytes as DDS
  delivered them) only while some client watches it, and each message is forwarded as it
  came, stamped with the receive time on the node's clock (simulated time with
  ``use_sim_time``, as the recorder stamps its bags).
- In simulated time the server offers the ``time`` capability and broadcasts every /clock.
- Client publishing: a client (a Foxglove Publish panel) may advertise a channel on one of
  ``client_publish_topics`` (default ``depth_setpoint``) with encoding ``cdr`` and the
  topic's own type; each message is checked (it must deserialize as that type) and
  published as the bytes it is.
- Services: each of ``services`` (default ``emergency_surface``, ``set_mode``) is offered once
  it exists in the graph; a client's call (CDR request) goes to the ROS service and its
  response comes back as CDR (a failure or timeout is the client's serviceCallFailure).

The SDK calls the listener and the service handlers on its own threads: subscriptions and
client messages are handed to the executor through a guard condition; a service call waits
on its ROS future there while the executor spins.

    python -m vbs_bringup.nodes.foxglove_node --ros-args -r __ns:=/vbs -p port:=8765
"""
from __future__ import annotations

import queue
import sys
import threading
from functools import partial

import foxglove
from foxglove.websocket import Capability, ServerListener, StatusLevel
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from vbs_sim.nodes.common import declare_parameters, run_node, stamp_to_ns

from vbs_bringup.bag.msgtypes import message_class
from vbs_bringup.bag.qos import adapt_offers
from vbs_bringup.bag.schema import SchemaError
from vbs_bringup.bag.selection import TopicFilter, is_hidden
from vbs_bringup.foxglove_bridge import (
    MESSAGE_ENCODING,
    ClientChannelRequest,
    SubscriberCounts,
    refuse_client_channel,
    schema_of,
    service_schema_of,
)
from vbs_bringup.nodes import foxglove_params
from vbs_bringup.nodes.recorder_node import qos_from_rclpy, qos_to_rclpy
from vbs_sim import topics


class _Listener(ServerListener):
    """The SDK's callbacks (its threads) -> requests for the executor thread."""

    def __init__(self, post) -> None:
        self._post = post

    def on_subscribe(self, client, channel) -> None:
        self._post(("subscribe", channel.topic))

    def on_unsubscribe(self, client, channel) -> None:
        self._post(("unsubscribe", channel.topic))

    def on_client_advertise(self, client, channel) -> None:
        self._post(("advertise", client.id, channel.id, ClientChannelRequest(
            channel.topic, channel.encoding, channel.schema_name)))

    def on_client_unadvertise(self, client, client_channel_id) -> None:
        self._post(("unadvertise", client.id, client_channel_id))

    def on_message_data(self, client, client_channel_id, data) -> None:
        self._post(("data", client.id, client_channel_id, bytes(data)))


class FoxgloveNode(Node):
    NODE_NAME = "foxglove"

    def __init__(self) -> None:
        super().__init__(self.NODE_NAME)
        p = declare_parameters(self, foxglove_params.PARAMETERS, foxglove_params.CHECKS)
        self._filter = TopicFilter(include_regex=p["include_regex"],
                                   exclude_regex=p["exclude_regex"], include_hidden=True)
        self._include_hidden = p["include_hidden"]     # action topics are hidden ones too
        self._publish_topics = {self.resolve_topic_name(t)
                                for t in p["client_publish_topics"] if t}
        self._service_names = {self.resolve_service_name(s) for s in p["services"] if s}
        self._service_timeout_s = p["service_timeout_s"]
        self._queue_depth = p["queue_depth"]
        self._sim_time = bool(self.get_parameter("use_sim_time").value)

        self._channels: dict[str, foxglove.Channel] = {}      # topic -> channel
        self._types: dict[str, str] = {}                        # topic -> ROS type
        self._skipped: set[str] = set()
        self._watched = SubscriberCounts()
        self._forwarding: dict[str, object] = {}
        self._client_publishers: dict[str, object] = {}
        self._client_channels: dict[tuple[int, int], tuple[str, type]] = {}
        self._offered: dict[str, tuple[object, type]] = {}     # name -> (client, srv class)
        self.forwarded = 0          # messages forwarded to clients
        self.before_clock = 0       # messages not forwarded before the first /clock
        self.client_messages = 0    # client messages published into the graph
        self._closed = False

        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._wake = self.create_guard_condition(self._handle_requests)
        foxglove.set_log_level("WARNING")   # the SDK's warnings (e.g. a client dropped) in the log
        capabilities = [Capability.ClientPublish, Capability.Services]
        if self._sim_time:
            capabilities.append(Capability.Time)
        self.server = foxglove.start_server(
            name=f"vbs {self.get_namespace()}", host=p["host"], port=p["port"],
            capabilities=capabilities, server_listener=_Listener(self._post),
            supported_encodings=[MESSAGE_ENCODING], message_backlog_size=p["message_backlog"])
        if self._sim_time:
            self.create_subscription(ClockMsg, topics.CLOCK, self._on_clock, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)   # runs on when sim time stalls
        self.create_timer(p["discovery_period_s"], self._discover, clock=steady)
        self._discover()
        time_kind = "simulated" if self._sim_time else "wall-clock"
        self.get_logger().info(
            f"foxglove: serving ws://{p['host']}:{self.server.port} ({time_kind} time; clients "
            f"may publish to {', '.join(sorted(self._publish_topics)) or 'nothing'})")

    # -- the graph ---------------------------------------------------------------------------
    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if (topic in self._channels or topic in self._skipped
                    or not self._filter.matches(topic)
                    or (is_hidden(topic) and not self._include_hidden)):
                continue
            if len(types) != 1:
                self._skip(topic, f"has {len(types)} types ({', '.join(types)})")
                continue
            try:
                message_class(types[0])
                schema = schema_of(types[0])
            except SchemaError as exc:
                self._skip(topic, str(exc))
                continue
            self._types[topic] = types[0]
            self._channels[topic] = foxglove.Channel(topic, schema=schema,
                                                     message_encoding=MESSAGE_ENCODING)
        for name, types in self.get_service_names_and_types():
            if name in self._service_names and name not in self._offered and len(types) == 1:
                self._offer_service(name, types[0])

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.get_logger().warning(f"not advertising {topic}: {reason}")

    def _offer_service(self, name: str, type_name: str) -> None:
        try:
            srv_class = message_class(type_name)
            schema = service_schema_of(type_name)
        except SchemaError as exc:
            self._service_names.discard(name)
            self.get_logger().warning(f"not offering service {name}: {exc}")
            return
        self._offered[name] = (self.create_client(srv_class, name), srv_class)
        self.server.add_services([foxglove.Service(name, schema=schema,
                                                   handler=partial(self._call_service, name))])
        self.get_logger().info(f"offering service {name} [{type_name}]")

    # -- requests from the SDK's threads, handled in the executor ----------------------------
    def _post(self, request: tuple) -> None:
        if not self._closed:
            self._requests.put(request)
            self._wake.trigger()

    def _handle_requests(self) -> None:
        while True:
            try:
                kind, *args = self._requests.get_nowait()
            except queue.Empty:
                return
            getattr(self, f"_on_{kind}")(*args)

    def _on_subscribe(self, topic: str) -> None:
        if not self._watched.add(topic) or topic not in self._channels:
            return
        offers = [qos_from_rclpy(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]
        qos = qos_to_rclpy(adapt_offers(offers, self._queue_depth))
        self._forwarding[topic] = self.create_subscription(
            message_class(self._types[topic]), topic,
            partial(self._forward, self._channels[topic]), qos, raw=True)

    def _on_unsubscribe(self, topic: str) -> None:
        if self._watched.remove(topic) and topic in self._forwarding:
            self.destroy_subscription(self._forwarding.pop(topic))

    def _on_advertise(self, client_id: int, channel_id: int, request: ClientChannelRequest):
        if request.topic not in self._types:
            self._discover()    # a topic that appeared since the last poll
        allowed = {t: self._types[t] for t in self._publish_topics if t in self._types}
        refusal = refuse_client_channel(request, allowed)
        if refusal:
            self.get_logger().warning(f"client {client_id}: {refusal}")
            self.server.publish_status(refusal, StatusLevel.Warning)
            return
        msg_class = message_class(self._types[request.topic])
        if request.topic not in self._client_publishers:
            self._client_publishers[request.topic] = self.create_publisher(
                msg_class, request.topic, QoSProfile(depth=10))
        self._client_channels[(client_id, channel_id)] = (request.topic, msg_class)
        self.get_logger().info(f"client {client_id} publishes to {request.topic}")

    def _on_unadvertise(self, client_id: int, channel_id: int) -> None:
        self._client_channels.pop((client_id, channel_id), None)

    def _on_data(self, client_id: int, channel_id: int, data: bytes) -> None:
        entry = self._client_channels.get((client_id, channel_id))
        if entry is None:
            return   # a refused channel: its refusal was reported when it was advertised
        topic, msg_class = entry
        try:
            deserialize_message(data, msg_class)   # only well-formed CDR reaches the graph
        except Exception as exc:  # rclpy raises bare exceptions for malformed CDR
            text = f"{topic}: a client message is not a valid {msg_class.__name__}: {exc}"
            self.get_logger().warning(text)
            self.server.publish_status(text, StatusLevel.Error)
            return
        self._client_publishers[topic].publish(data)
        self.client_messages += 1

    # -- data to the clients -----------------------------------------------------------------
    def _forward(self, channel: foxglove.Channel, data: bytes) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._sim_time and now_ns == 0:
            # no /clock taken yet: a log time of 0 would put the message at the run's start
            # (seen: 42.6 s before its own stamp); the first frames wait for the clock
            if not self.before_clock:
                self.get_logger().info("simulated time: messages before the first /clock "
                                       "are not forwarded")
            self.before_clock += 1
            return
        channel.log(data, log_time=now_ns)
        self.forwarded += 1

    def _on_clock(self, msg: ClockMsg) -> None:
        self.server.broadcast_time(stamp_to_ns(msg.clock))

    # -- services (called on an SDK thread) --------------------------------------------------
    def _call_service(self, name: str, request: foxglove.ServiceRequest) -> bytes:
        client, srv_class = self._offered[name]
        if request.encoding != MESSAGE_ENCODING:
            raise ValueError(f"{name}: request encoding {request.encoding!r}; send "
                             f"{MESSAGE_ENCODING}")
        try:
            ros_request = deserialize_message(request.payload, srv_class.Request)
        except Exception as exc:  # rclpy raises bare exceptions for malformed CDR
            raise ValueError(f"{name}: the request is not a CDR {srv_class.__name__} request: "
                             f"{exc}") from None
        if not client.service_is_ready():
            raise RuntimeError(f"{name}: no ROS service server answers")
        future = client.call_async(ros_request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(self._service_timeout_s):
            future.cancel()
            raise TimeoutError(f"{name}: no answer within {self._service_timeout_s} s")
        self.get_logger().info(f"client {request.client_id} called {name}")
        return serialize_message(future.result())

    def destroy_node(self) -> None:
        self._closed = True
        self.server.stop()
        print(f"foxglove: stopped; forwarded {self.forwarded} messages, published "
              f"{self.client_messages} client messages", flush=True)
        super().destroy_node()


def main() -> int:
    return run_node(FoxgloveNode, errors=(RuntimeError,))


if __name__ == "__main__":
    sys.exit(main())
