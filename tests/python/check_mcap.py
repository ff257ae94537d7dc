#!/usr/bin/env python3
"""Reads cogmap MCAP recordings with the independent Python `mcap` reader.

Usage: check_mcap.py FILE.mcap [FILE.1.mcap ...]

For every file: the summary's schemas are JSON Schemas, its channels carry
JSON, every message parses as JSON, the first message is the session and
frame times never go back. Prints one JSON object on stdout: the message
count per topic over all files (from the messages read, checked against
each file's summary statistics), and the files' sizes.
"""

import json
import os
import sys

from mcap.reader import make_reader

EXPECTED_TOPICS = {
    "/cogmap/session", "/robot/frame", "/robot/command", "/cogmap/mode",
    "/cogmap/mode_cause", "/cogmap/modelling_outcome", "/cogmap/map", "/cogmap/end",
}


def fail(msg):
    print(f"check_mcap: {msg}", file=sys.stderr)
    sys.exit(1)


def main(paths):
    counts = {}
    sizes = []
    last_t = -1
    for path in paths:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                fail(f"{path}: no summary section")
            topics = {c.topic for c in summary.channels.values()}
            if topics != EXPECTED_TOPICS:
                fail(f"{path}: channels {sorted(topics)}")
            for c in summary.channels.values():
                schema = summary.schemas[c.schema_id]
                if c.message_encoding != "json" or schema.encoding != "jsonschema":
                    fail(f"{path}: {c.topic} is {c.message_encoding}/{schema.encoding}")
                json.loads(schema.data)
            file_counts = {}
            first = True
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                body = json.loads(message.data)
                if first and channel.topic != "/cogmap/session":
                    fail(f"{path}: the first message is on {channel.topic}")
                first = False
                if channel.topic == "/robot/frame":
                    if body["t_ns"] < last_t:
                        fail(f"{path}: frame time goes back at {body['t_ns']}")
                    last_t = body["t_ns"]
                    if not isinstance(body["readings"], list):
                        fail(f"{path}: a frame without readings")
                file_counts[channel.topic] = file_counts.get(channel.topic, 0) + 1
            stats = {summary.channels[k].topic: v
                     for k, v in summary.statistics.channel_message_counts.items()}
            for topic, n in file_counts.items():
                if stats.get(topic, 0) != n:
                    fail(f"{path}: {topic}: read {n}, statistics say {stats.get(topic)}")
            for topic, n in file_counts.items():
                counts[topic] = counts.get(topic, 0) + n
        sizes.append(os.path.getsize(path))
    print(json.dumps({"messages": counts, "sizes": sizes}))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        fail("usage: check_mcap.py FILE.mcap [FILE.1.mcap ...]")
    main(sys.argv[1:])
