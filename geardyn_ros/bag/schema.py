"""ROS 2 message definitions and type hashes from the installed interface packages.

rosbag2 stores a type's schema as ``ros2msg`` text: the root type's ``.msg`` file, then each
nested type once (depth first) after a line of 80 ``=`` and a line ``MSG: pkg/Type``. The
type hash (RIHS01) is the one rosidl generated into ``share/<pkg>/msg/<Type>.json``.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

__all__ = ["message_definition", "normalise_type", "type_hash"]

PRIMITIVES = frozenset(
    [
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    ]
)
SEPARATOR = "=" * 80


def normalise_type(name: str) -> str:
    """``pkg/msg/Type`` from ``pkg/msg/Type`` or ``pkg/Type``."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and parts[1] == "msg":
        return name
    raise ValueError(f"message type {name!r} is not of the form pkg/msg/Type")


def _prefixes() -> list[Path]:
    paths = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [*paths, Path(sys.prefix)]


def _share_file(type_name: str, suffix: str) -> Path:
    pkg, _, typ = normalise_type(type_name).split("/")
    for prefix in _prefixes():
        f = prefix / "share" / pkg / "msg" / f"{typ}{suffix}"
        if f.is_file():
            return f
    raise LookupError(
        f"no {typ}{suffix} of package {pkg} under {', '.join(str(p) for p in _prefixes())}: "
        "is the interface package installed?"
    )


@functools.cache
def _msg_text(type_name: str) -> str:
    return _share_file(type_name, ".msg").read_text()


def _nested(type_name: str, text: str) -> list[str]:
    """The non-primitive field types of a .msg text, as pkg/msg/Type, in order."""
    pkg = normalise_type(type_name).split("/")[0]
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        field_type = line.split()[0]  # constants are always of primitive types
        base = re.sub(r"\[.*\]$", "", field_type).split("<=")[0]
        if base in PRIMITIVES:
            continue
        if base == "Header":
            base = "std_msgs/Header"
        elif "/" not in base:
            base = f"{pkg}/{base}"
        out.append(normalise_type(base))
    return out


@functools.cache
def message_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``type_name`` (nested types included)."""
    root = normalise_type(type_name)
    parts = [_msg_text(root).rstrip("\n")]
    seen = {root}

    def visit(t: str) -> None:
        for sub in _nested(t, _msg_text(t)):
            if sub in seen:
                continue
            seen.add(sub)
            pkg, _, typ = sub.split("/")
            parts.append(f"{SEPARATOR}\nMSG: {pkg}/{typ}\n{_msg_text(sub).rstrip(chr(10))}")
            visit(sub)

    visit(root)
    return "\n".join(parts) + "\n"


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash rosidl generated for ``type_name``."""
    root = normalise_type(type_name)
    data = json.loads(_share_file(root, ".json").read_text())
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == root:
            return entry["hash_string"]
    raise LookupError(f"{root}: no type hash in its generated JSON description")
