"""YAML text of ``metadata.yaml``, the ``rosbag2`` MCAP metadata record and the channels'
``offered_qos_profiles``, by PyYAML (rosbag2 reads any valid YAML with yaml-cpp).

Block style in the order given (rosbag2's key order), sequences indented under their key as
yaml-cpp writes them, ``None`` as ``~``; strings are quoted only where YAML needs it.
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["dump"]


class _Dumper(yaml.SafeDumper):
    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)  # "key:\n  - item", as yaml-cpp


def _none(dumper: yaml.SafeDumper, _: None) -> Any:
    return dumper.represent_scalar("tag:yaml.org,2002:null", "~")


_Dumper.add_representer(type(None), _none)


def dump(value: object) -> str:
    """The YAML document for ``value`` (dict / list / str / int / float / bool / None),
    without a trailing newline (as yaml-cpp's ``YAML::Dump``)."""
    return yaml.dump(value, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 16).rstrip("\n")
