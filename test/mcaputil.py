"""Reading MCAP files in tests: every message decoded by ``rclpy.serialization`` (and by
``mcap_ros2`` from the file's own schema text), or record by record up to a cut."""
from __future__ import annotations

import importlib
import struct
from collections import defaultdict

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message


def message_type(name: str):
    pkg, _, cls = name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), cls)


def read_all(path):
    """topic -> [(log_time, decoded by rclpy, decoded by mcap_ros2)], and the summary."""
    out = defaultdict(list)
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, msg, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            out[channel.topic].append(
                (msg.log_time, deserialize_message(msg.data, message_type(schema.name)),
                 decoded))
    return out, summary


def read_until_cut(path):
    """A file without summary (a killed writer), record by record: topic -> [decoded by
    rclpy], and the exception that ended the read (None: the file was complete)."""
    schemas, channels, out = {}, {}, defaultdict(list)
    error = None
    with open(path, "rb") as fh:
        try:
            for record in StreamReader(fh).records:
                kind = type(record).__name__
                if kind == "Schema":
                    schemas[record.id] = record
                elif kind == "Channel":
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels[record.channel_id]
                    out[ch.topic].append(deserialize_message(
                        record.data, message_type(schemas[ch.schema_id].name)))
        except (McapError, EOFError, struct.error) as exc:
            error = exc
    return out, error
