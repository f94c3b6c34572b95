"""A serializer that hands LCM message bytes through undecoded, keeping a short history.

LcmSubscriberSystem with a PySerializer decodes inside the subscriber, so a truncated
or foreign message would raise out of Simulator.AdvanceTo, and its output is only the
latest message. With RawLcmHistorySerializer the subscriber's output is a tuple of the
last `HISTORY` received messages as (sequence number, bytes) pairs, oldest first (()
before the first message). A downstream system decodes and validates each message it
has not seen yet (sequence number above the last it processed), so a bad message
followed quickly by a good one is still noticed and logged.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.lcm import SerializerInterface

HISTORY = 32  # messages kept; the receiver drains them every few milliseconds


class RawLcmHistorySerializer(SerializerInterface):
    """Deserializes by appending (seq, bytes) to the previous value (receive only)."""

    def __init__(self):
        SerializerInterface.__init__(self)

    def CreateDefaultValue(self) -> AbstractValue:
        return AbstractValue.Make(())

    def Deserialize(self, message_bytes: bytes, abstract_value: AbstractValue) -> None:
        # LcmSubscriberSystem hands in its current message value, so this appends.
        history = abstract_value.get_value()
        seq = history[-1][0] + 1 if history else 1
        abstract_value.set_value((history + ((seq, bytes(message_bytes)),))[-HISTORY:])

    def Serialize(self, abstract_value: AbstractValue) -> bytes:
        raise NotImplementedError("RawLcmHistorySerializer is for LcmSubscriberSystem only")
