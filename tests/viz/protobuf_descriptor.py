"""Just enough of protobuf's wire format to read a ``FileDescriptorSet``: message and enum names,
fields with their number, label, type and type name. For comparing the foxglove-sdk's compiled
schemas (``foxglove.messages.SceneUpdate.get_schema()``, encoding ``protobuf``) with the JSON
Schema files we ship; the field numbers are those of ``google/protobuf/descriptor.proto``."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

# FieldDescriptorProto.Type
TYPE_NAMES = {
    1: "double", 2: "float", 3: "int64", 4: "uint64", 5: "int32", 6: "fixed64", 7: "fixed32",
    8: "bool", 9: "string", 10: "group", 11: "message", 12: "bytes", 13: "uint32", 14: "enum",
    15: "sfixed32", 16: "sfixed64", 17: "sint32", 18: "sint64",
}  # fmt: skip
LABEL_REPEATED = 3


@dataclass
class Field:
    name: str = ""
    number: int = 0
    label: int = 1
    type: str = ""
    type_name: str = ""  # ".foxglove.Pose" for messages and enums

    @property
    def repeated(self) -> bool:
        return self.label == LABEL_REPEATED


@dataclass
class Enum:
    name: str = ""
    values: dict[str, int] = field(default_factory=dict)


@dataclass
class Message:
    name: str = ""
    fields: list[Field] = field(default_factory=list)


def _varint(data: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7


def _records(data: bytes) -> Iterator[tuple[int, int | bytes]]:
    """(field number, value) of one message: varints as int, length-delimited as bytes."""
    pos = 0
    while pos < len(data):
        tag, pos = _varint(data, pos)
        number, wire = tag >> 3, tag & 7
        if wire == 0:
            value, pos = _varint(data, pos)
            yield number, value
        elif wire == 2:
            length, pos = _varint(data, pos)
            yield number, data[pos : pos + length]
            pos += length
        elif wire == 1:
            pos += 8
        elif wire == 5:
            pos += 4
        else:
            raise ValueError(f"wire type {wire} in a descriptor")


def _text(value: int | bytes) -> str:
    assert isinstance(value, bytes)
    return value.decode()


def _field(data: bytes) -> Field:
    f = Field()
    for number, value in _records(data):
        if number == 1:
            f.name = _text(value)
        elif number == 3:
            assert isinstance(value, int)
            f.number = value
        elif number == 4:
            assert isinstance(value, int)
            f.label = value
        elif number == 5:
            assert isinstance(value, int)
            f.type = TYPE_NAMES[value]
        elif number == 6:
            f.type_name = _text(value)
    return f


def _enum(data: bytes, scope: str) -> Enum:
    e = Enum()
    for number, value in _records(data):
        if number == 1:
            e.name = f"{scope}.{_text(value)}"
        elif number == 2:
            assert isinstance(value, bytes)
            name, num = "", 0
            for n, v in _records(value):
                if n == 1:
                    name = _text(v)
                elif n == 2:
                    assert isinstance(v, int)
                    num = v
            e.values[name] = num
    return e


def _message(data: bytes, scope: str, messages: dict[str, Message], enums: dict[str, Enum]) -> None:
    msg = Message()
    nested: list[bytes] = []
    nested_enums: list[bytes] = []
    for number, value in _records(data):
        assert not isinstance(value, int) or number not in (1, 2, 3, 4)
        if number == 1:
            msg.name = f"{scope}.{_text(value)}"
        elif number == 2:
            assert isinstance(value, bytes)
            msg.fields.append(_field(value))
        elif number == 3:
            assert isinstance(value, bytes)
            nested.append(value)
        elif number == 4:
            assert isinstance(value, bytes)
            nested_enums.append(value)
    messages[msg.name] = msg
    for item in nested:
        _message(item, msg.name, messages, enums)
    for item in nested_enums:
        e = _enum(item, msg.name)
        enums[e.name] = e


def read_descriptor_set(data: bytes) -> tuple[dict[str, Message], dict[str, Enum]]:
    """Every message and enum of a FileDescriptorSet, by full name (``.foxglove.Pose``)."""
    messages: dict[str, Message] = {}
    enums: dict[str, Enum] = {}
    for number, file in _records(data):
        if number != 1:
            continue
        assert isinstance(file, bytes)
        package = ""
        for n, v in _records(file):
            if n == 2:
                package = _text(v)
        scope = f".{package}" if package else ""
        for n, v in _records(file):
            if n == 4:
                assert isinstance(v, bytes)
                _message(v, scope, messages, enums)
            elif n == 5:
                assert isinstance(v, bytes)
                e = _enum(v, scope)
                enums[e.name] = e
    return messages, enums
