"""What SIL tests compare a bag with: the offline run's messages, flattened field by field."""

from __future__ import annotations

from typing import Any

import step_msgs as sm

from epw_sim.offline import run


def flat(msg: Any, prefix: str = "", bits: bool = False) -> dict[str, object]:
    """Dotted field name -> value (numbers, strings) of a message, recursively; ``bits``:
    floats as ``float.hex``, so equality is bit for bit (-0.0 is not 0.0)."""
    def val(v: object) -> object:
        return float(v).hex() if bits and isinstance(v, float) else v

    out: dict[str, object] = {}
    for name in msg.get_fields_and_field_types():
        v = getattr(msg, name)
        key = prefix + name
        if hasattr(v, "get_fields_and_field_types"):
            out.update(flat(v, key + ".", bits))
        elif isinstance(v, (int, float, str)):
            out[key] = val(v)
        else:
            for i, item in enumerate(v):
                if hasattr(item, "get_fields_and_field_types"):
                    out.update(flat(item, f"{key}[{i}].", bits))
                else:
                    out[f"{key}[{i}]"] = val(item)
    return out


def offline_messages(scn: Any) -> dict[str, list]:
    """Topic -> the messages of every sample of the offline run (step_msgs), in order."""
    out: dict[str, list] = {}

    def on_step(rec: Any) -> None:
        t = rec.t_ns
        msgs = sm.plant_messages(rec.out, t) + sm.voltage_messages(rec.applied, t)
        msgs += sm.command_messages(rec.cmd, t)
        msgs += sm.reference_messages(rec.ref0, rec.ref1, t, scn.ts_ns, rec.delta_cmd,
                                      rec.delta, rec.delta_rate)
        for topic, m in msgs:
            out.setdefault(topic, []).append(m)

    run(scn, on_step)
    return out
