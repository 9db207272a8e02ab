#!/usr/bin/env python3
"""Independent reader of a touchplan-record MCAP file (the `mcap` package from PyPI).

Usage: read_mcap.py FILE.mcap

Reads the summary section, every message (CRCs checked by the reader), every attachment and
metadata record, parses every message as JSON, and prints one JSON object: per topic the message
count, schema name and encodings, the first and last log time and the first message; the
summary's statistics; the attachments (name, media type, size); the metadata records. Exit 1 if
anything cannot be read.
"""
import json
import sys

from mcap.reader import make_reader


def main(path):
    out = {"topics": {}, "summary_message_count": None, "attachments": [], "metadata": {}}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None:
            print("no summary section", file=sys.stderr)
            return 1
        if summary.statistics is not None:
            out["summary_message_count"] = summary.statistics.message_count
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            out["topics"][ch.topic] = {
                "count": 0,
                "schema": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "message_encoding": ch.message_encoding,
                "channel_metadata": dict(ch.metadata),
                "first_log_time": None,
                "last_log_time": None,
                "first": None,
            }
            if schema is not None:
                json.loads(schema.data)  # the schema itself must be JSON
        for _schema, channel, message in reader.iter_messages():
            obj = json.loads(message.data)
            t = out["topics"][channel.topic]
            if not isinstance(obj, dict):
                print(f"{channel.topic}: not an object", file=sys.stderr)
                return 1
            if t["first"] is None:
                t["first"] = obj
                t["first_log_time"] = message.log_time
            t["last_log_time"] = message.log_time
            t["count"] += 1
        for a in reader.iter_attachments():
            out["attachments"].append(
                {"name": a.name, "media_type": a.media_type, "size": len(a.data)}
            )
        for m in reader.iter_metadata():
            out["metadata"][m.name] = dict(m.metadata)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
