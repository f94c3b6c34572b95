"""A serializer that hands LCM message bytes through undecoded.

LcmSubscriberSystem with a PySerializer decodes inside the subscriber, so a truncated
or foreign message would raise out of Simulator.AdvanceTo. With RawLcmSerializer the
subscriber outputs the raw `bytes` (b"" before the first message) and a downstream
system decodes and validates them, turning a bad message into a logged event.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.lcm import SerializerInterface


class RawLcmSerializer(SerializerInterface):
    """Serializes `bytes` values as themselves."""

    def __init__(self):
        SerializerInterface.__init__(self)

    def CreateDefaultValue(self) -> AbstractValue:
        return AbstractValue.Make(b"")

    def Deserialize(self, message_bytes: bytes, abstract_value: AbstractValue) -> None:
        abstract_value.set_value(bytes(message_bytes))

    def Serialize(self, abstract_value: AbstractValue) -> bytes:
        return bytes(abstract_value.get_value())
