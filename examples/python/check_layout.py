#!/usr/bin/env python3
"""Checks touchplan_types.py against ipc/LAYOUT.md: type name, size, alignment, and every
field's name, offset and size. Standard library only.

    python3 examples/python/check_layout.py [path/to/LAYOUT.md]

Exit 0 when every type defined in touchplan_types.py matches; 1 with one line per mismatch.
Types of LAYOUT.md that the module does not mirror are listed as a note (not an error).
"""

import ctypes
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, HERE)

import touchplan_types as tt  # noqa: E402

SECTION = re.compile(r"^## (\w+) — `([^`]+)` \((\d+) bytes, align (\d+)\)")
ROW = re.compile(r"^\| (\w+) \| (\d+) \| (\d+) \|")


def parse(path):
    """{name: (type_name, size, align, [(field, offset, size)])} from LAYOUT.md."""
    types = {}
    current = None
    with open(path, encoding="utf-8") as f:
        for line in f:
            m = SECTION.match(line)
            if m:
                current = m.group(1)
                types[current] = (m.group(2), int(m.group(3)), int(m.group(4)), [])
                continue
            m = ROW.match(line)
            if m and current is not None:
                types[current][3].append((m.group(1), int(m.group(2)), int(m.group(3))))
    return types


def check(layout):
    errors = []
    for name, cls in tt.CONTRACT_TYPES.items():
        if name not in layout:
            errors.append(f"{name}: not in LAYOUT.md")
            continue
        type_name, size, align, fields = layout[name]
        if cls.type_name() != type_name:
            errors.append(f"{name}: type name {cls.type_name()!r}, LAYOUT.md {type_name!r}")
        if ctypes.sizeof(cls) != size:
            errors.append(f"{name}: size {ctypes.sizeof(cls)}, LAYOUT.md {size}")
        if ctypes.alignment(cls) != align:
            errors.append(f"{name}: align {ctypes.alignment(cls)}, LAYOUT.md {align}")
        ours = [(f, getattr(cls, f).offset, getattr(cls, f).size) for f, _ in cls._fields_]
        if ours != fields:
            errors.append(f"{name}: fields {ours}, LAYOUT.md {fields}")
    return errors


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "..", "..", "ipc", "LAYOUT.md")
    layout = parse(path)
    if not layout:
        print(f"{path}: no type sections found", file=sys.stderr)
        return 1
    errors = check(layout)
    for e in errors:
        print(e, file=sys.stderr)
    missing = sorted(set(layout) - set(tt.CONTRACT_TYPES))
    if missing:
        print(f"note: not mirrored in touchplan_types.py: {', '.join(missing)}")
    print(f"{len(tt.CONTRACT_TYPES) - len(errors)}/{len(tt.CONTRACT_TYPES)} types match {path}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
