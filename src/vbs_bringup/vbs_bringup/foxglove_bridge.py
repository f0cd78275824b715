"""What the foxglove node needs of the ROS graph, without ROS: the schemas it advertises
(the recorder's own ros2msg text, :mod:`vbs_bringup.bag.schema`), the rules for what a client
may publish, and the per-topic subscriber count that decides when a ROS subscription exists.

A Foxglove client (the app, or any client of the Foxglove WebSocket protocol) sees one channel
per graph topic: schema name ``pkg/msg/Type``, schema encoding ``ros2msg`` with the full
definition text (what rosbag2 writes into a bag), message encoding ``cdr``; the payloads are
the CDR bytes as DDS delivered them. Services are advertised the same way, with the request
and response sections of the ``.srv`` as ``pkg/srv/Type_Request`` / ``_Response``.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import foxglove

from vbs_bringup.bag.schema import MessageDefinition, message_definition, normalize_type_name

MESSAGE_ENCODING = "cdr"


def schema_of(type_name: str) -> foxglove.Schema:
    """The Foxglove schema of a ROS type: ``pkg/msg/Type``, ros2msg (or ros2idl), full text."""
    definition: MessageDefinition = message_definition(type_name)
    return foxglove.Schema(name=definition.type_name, encoding=definition.encoding,
                           data=definition.text.encode())


def service_schema_of(type_name: str) -> foxglove.ServiceSchema:
    """The Foxglove schema of a ROS service type (``std_srvs/srv/Trigger``): request and
    response as ``<type>_Request`` / ``<type>_Response``, CDR encoded."""
    name = normalize_type_name(type_name)

    def part(suffix: str) -> foxglove.MessageSchema:
        return foxglove.MessageSchema(encoding=MESSAGE_ENCODING, schema=schema_of(name + suffix))

    return foxglove.ServiceSchema(name, request=part("_Request"), response=part("_Response"))


@dataclass(frozen=True)
class ClientChannelRequest:
    """A channel a client advertises to publish on (the protocol's client ``advertise``)."""
    topic: str
    encoding: str
    schema_name: str


def refuse_client_channel(request: ClientChannelRequest, allowed: Mapping[str, str]
                          ) -> str | None:
    """Why the client may not publish on this channel, or None when it may. ``allowed``:
    topic -> ROS type of the topics clients may publish to (types as the graph has them)."""
    if request.topic not in allowed:
        return (f"publishing to {request.topic} is not allowed; allowed: "
                f"{', '.join(sorted(allowed)) or 'none'}")
    if request.encoding != MESSAGE_ENCODING:
        return f"{request.topic}: encoding {request.encoding!r} refused; send {MESSAGE_ENCODING}"
    want = normalize_type_name(allowed[request.topic])
    try:
        given = normalize_type_name(request.schema_name)
    except LookupError:
        given = request.schema_name
    if given != want:
        return f"{request.topic} carries {want}, not {request.schema_name!r}"
    return None


class SubscriberCounts:
    """How many client subscriptions each topic has: the ROS subscription of a topic exists
    while its count is above zero (nothing is taken from DDS for a topic nobody watches)."""

    def __init__(self) -> None:
        self._counts: dict[str, int] = {}

    def add(self, topic: str) -> bool:
        """Count one more; True when it is the first (subscribe now)."""
        self._counts[topic] = self._counts.get(topic, 0) + 1
        return self._counts[topic] == 1

    def remove(self, topic: str) -> bool:
        """Count one fewer; True when it was the last (unsubscribe now)."""
        count = self._counts.get(topic, 0)
        if count <= 1:
            self._counts.pop(topic, None)
            return count == 1
        self._counts[topic] = count - 1
        return False

    def __contains__(self, topic: str) -> bool:
        return topic in self._counts
