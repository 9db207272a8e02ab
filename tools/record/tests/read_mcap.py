#!/usr/bin/env python3
"""Independent reader of a touchplan-record MCAP file (the `mcap` package from PyPI).

Usage: read_mcap.py FILE.mcap

Reads the summary section and every message (CRCs checked by the reader), parses every message
as JSON, and prints one JSON object: per topic the message count, schema name and encodings,
plus the summary's statistics. Exit 1 if anything cannot be read.
"""
import json
import sys

from mcap.reader import make_reader


def main(path):
    out = {"topics": {}, "summary_message_count": None}
    with open(path, "rb") as f:
        reader = make_reader(f)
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
            }
            if schema is not None:
                json.loads(schema.data)  # the schema itself must be JSON
        for _schema, channel, message in reader.iter_messages():
            obj = json.loads(message.data)
            if not isinstance(obj, dict) or "header" not in obj:
                print(f"{channel.topic}: not a sample object", file=sys.stderr)
                return 1
            out["topics"][channel.topic]["count"] += 1
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
