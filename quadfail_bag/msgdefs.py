"""Full message definitions (ros2msg, with every dependency) and type hashes, as rosbag2 stores them.

Read from the interface files the ROS packages install (`share/<pkg>/msg/<Name>.msg` and `.json`):
through the ament index on a full ROS install, next to the Python environment with the PyPI wheels.
"""

from __future__ import annotations

import json
import os
import re
import sys
from functools import cache
from pathlib import Path

SEPARATOR = "=" * 80
BUILTIN_TYPES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
}


class MessageDefinitionError(LookupError):
    pass


def _share_dir(package: str) -> Path:
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import get_package_share_directory

            return Path(get_package_share_directory(package))
        except (LookupError, OSError, ValueError):
            pass
    path = Path(sys.prefix) / "share" / package
    if path.is_dir():
        return path
    raise MessageDefinitionError(f"no installed interface files for package {package!r} (looked in {path})")


def _split(type_name: str) -> tuple[str, str]:
    """'nav_msgs/msg/Odometry' or 'nav_msgs/Odometry' -> ('nav_msgs', 'Odometry')."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise MessageDefinitionError(f"not a message type name: {type_name!r}")


def _msg_text(package: str, name: str) -> str:
    path = _share_dir(package) / "msg" / f"{name}.msg"
    try:
        return path.read_text()
    except OSError as exc:
        raise MessageDefinitionError(f"cannot read {path}: {exc.strerror}") from exc


def _dependencies(package: str, text: str) -> list[str]:
    """Message types a .msg text uses, as 'pkg/Name', in order of first use."""
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        field_type = re.split(r"\s+", line)[0]  # constants are builtin types, so they drop out below
        base = re.sub(r"\[.*\]$", "", field_type).split("<=")[0]
        if base in BUILTIN_TYPES:
            continue
        dep = base if "/" in base else ("std_msgs/Header" if base == "Header" else f"{package}/{base}")
        if dep not in deps:
            deps.append(dep)
    return deps


@cache
def message_definition(type_name: str) -> str:
    """The ros2msg schema text: the type's .msg, then each dependency after a separator line."""
    package, name = _split(type_name)
    text = _msg_text(package, name)
    seen: list[str] = []
    parts = [text]
    stack = list(reversed(_dependencies(package, text)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.append(dep)
        dep_package, dep_name = _split(dep)
        dep_text = _msg_text(dep_package, dep_name)
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{dep_text}")
        stack.extend(reversed([d for d in _dependencies(dep_package, dep_text) if d not in seen]))
    return "\n".join(parts)


@cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash rosidl generated for the type."""
    package, name = _split(type_name)
    path = _share_dir(package) / "msg" / f"{name}.json"
    try:
        hashes = json.loads(path.read_text())["type_hashes"]
    except (OSError, KeyError, ValueError) as exc:
        raise MessageDefinitionError(f"no type hash for {type_name} in {path}") from exc
    full = f"{package}/msg/{name}"
    for entry in hashes:
        if entry["type_name"] == full:
            return entry["hash_string"]
    raise MessageDefinitionError(f"no type hash for {full} in {path}")
