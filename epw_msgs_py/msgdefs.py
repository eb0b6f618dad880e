"""Message definitions and type hashes from the installed interface packages.

``full_definition`` reproduces rosbag2's ``LocalMessageDefinitionSource``: the root ``.msg``
text verbatim, then each dependency (depth-first, each type once, dependencies of one file in
sorted order) as ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n" + text``, dependency names spelled
as they appear in the referencing file (``geometry_msgs/Pose``, without ``/msg/``).  Without a
``.msg`` file the ``.idl`` texts are used the same way (encoding ``ros2idl``).
"""

from __future__ import annotations

import json
import os
import re
import sys
from functools import cache
from pathlib import Path

from epw_msgs_py.errors import DefinitionError

_DELIMITER = "=" * 80 + "\n"
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_2 = re.compile(rf"^({_NAME})/({_NAME})$")
_TYPE_3 = re.compile(rf"^({_NAME})/({_NAME})/({_NAME})$")
# Same patterns as rosbag2: a field type at the start of a line, optionally an array suffix.
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string"
    .split()
)


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``"pkg/msg/Type"`` or ``"pkg/Type"`` -> ``(pkg, "msg", Type)``."""
    m = _TYPE_3.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    m = _TYPE_2.match(type_name)
    if m:
        return m.group(1), "msg", m.group(2)
    raise DefinitionError(
        f"type name {type_name!r} is not of the form 'pkg/msg/Type' (or 'pkg/Type')"
    )


def share_dirs(package: str) -> list[Path]:
    """Candidate ``share/<package>`` folders: AMENT_PREFIX_PATH entries, then this interpreter's
    prefix, then the prefix the package's Python module was imported from."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    mod = sys.modules.get(package)
    if mod is not None and mod.__file__:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py
        prefixes.append(str(Path(mod.__file__).resolve().parents[4]))
    out: list[Path] = []
    for prefix in prefixes:
        d = Path(prefix) / "share" / package
        if d.is_dir() and d not in out:
            out.append(d)
    return out


def _interface_file(type_name: str, ext: str) -> Path | None:
    pkg, ns, name = split_type_name(type_name)
    for d in share_dirs(pkg):
        f = d / ns / f"{name}{ext}"
        if f.is_file():
            return f
    return None


@cache
def _file_text(type_name: str, ext: str) -> str | None:
    f = _interface_file(type_name, ext)
    return None if f is None else f.read_text(encoding="utf-8")


def _dependencies(text: str, ext: str, package: str) -> list[str]:
    deps: set[str] = set()
    if ext == ".msg":
        for m in _MSG_FIELD_TYPE.finditer(text):
            t = m.group(1)
            if t in _PRIMITIVES:
                continue
            deps.add(t if "/" in t else f"{package}/{t}")
    else:
        deps.update(m.group(1) for m in _IDL_INCLUDE.finditer(text))
    return sorted(deps)


def _concatenate(root: str, ext: str, tag: str) -> str:
    seen: set[str] = set()

    def walk(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionError(f"definition of {root!r} nests too deeply")
        text = _file_text(type_name, ext)
        if text is None:
            raise DefinitionError(f"no {ext} file for {type_name!r} (needed by {root!r})")
        out = [text]
        for dep in _dependencies(text, ext, split_type_name(type_name)[0]):
            if dep not in seen:
                seen.add(dep)
                out.append("\n" + _DELIMITER + f"{tag}: {dep}\n" + walk(dep, depth - 1))
        return "".join(out)

    return walk(root, 50)


@cache
def full_definition(type_name: str) -> tuple[str, str]:
    """Complete definition of ``type_name`` as rosbag2 stores it: ``(encoding, text)`` with
    encoding ``"ros2msg"`` (or ``"ros2idl"`` when no .msg file exists).

    Raises DefinitionError if neither form can be resolved from the installed share folders.
    """
    split_type_name(type_name)
    if _file_text(type_name, ".msg") is not None:
        return "ros2msg", _concatenate(type_name, ".msg", "MSG")
    if _file_text(type_name, ".idl") is not None:
        pkg, ns, name = split_type_name(type_name)
        root = f"{pkg}/{ns}/{name}"
        return "ros2idl", _DELIMITER + f"IDL: {root}\n" + _concatenate(root, ".idl", "IDL")
    raise DefinitionError(
        f"no .msg or .idl definition of {type_name!r} under "
        f"{[str(d) for d in share_dirs(split_type_name(type_name)[0])] or 'any share folder'}"
    )


@cache
def type_hash(type_name: str) -> str:
    """RIHS01 type hash of ``type_name`` from its ``.json`` type description, or ``""`` if the
    installed package ships none (as rosbag2 records an unknown hash)."""
    f = _interface_file(type_name, ".json")
    if f is None:
        return ""
    pkg, ns, name = split_type_name(type_name)
    wanted = f"{pkg}/{ns}/{name}"
    try:
        doc = json.loads(f.read_text(encoding="utf-8"))
        for entry in doc["type_hashes"]:
            if entry["type_name"] == wanted:
                return str(entry["hash_string"])
    except (ValueError, KeyError, TypeError) as err:
        raise DefinitionError(f"{f}: not a type description file ({err})") from err
    raise DefinitionError(f"{f}: no type hash for {wanted!r}")
