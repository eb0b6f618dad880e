"""The Foxglove layout shipped with the project (``foxglove_layout.json``), built with
foxglove-sdk's layout classes from the contract's topic names.

    python -m epw_live.layout > epw_live/foxglove_layout.json

Panels (the paper's key plots): wheel angles and speeds against the reference, the tracking
error in mm (a user script: the reference at each wheel state's stamp, the wheel radius
measured from the odometry as in :mod:`.frame`), v_d and v_q, i_q, the path (x, y) from
``/epw/odom``, the steering angle, and the plant's ``/diagnostics``; beside the plots a 3D panel
of the scene (``/epw/scene/chair``: the chair and its path, ``/epw/scene/reference``: the
reference path, in ``odom``: :mod:`epw_plant.scene`), a Teleop panel on ``/epw/cmd_vel``
(geometry_msgs/Twist, for the free-drive mode) and a safe-stop button
(``/epw/plant/safe_stop``).  Series use the header stamp (simulated time).
``tests/test_live_parts.py`` checks that the shipped file is this output and names only served
topics.
"""

from __future__ import annotations

import json
import re
from typing import Any

from epw_msgs_py import contract as c

ERROR_TOPIC = "/foxglove_script/tracking_error"
RIGHT, LEFT = "#2b6cb0", "#c05621"

TRACKING_ERROR_SCRIPT = f"""\
// Tracking error S_ref - S = R (alpha_ref - alpha) in mm, per wheel, at each wheel state.
// The reference node publishes `lead` samples ahead: references are kept by stamp.
// R is measured as the dashboard does: odometry speed v = R (w_r + w_l) / 2.
import {{ Input }} from "./types.ts";

type Output = {{ right_mm: number; left_mm: number }};
type Event = Input<"{c.WHEEL_STATES}"> | Input<"{c.WHEEL_REFERENCE}"> | Input<"{c.ODOM}">;

export const inputs = ["{c.WHEEL_STATES}", "{c.WHEEL_REFERENCE}", "{c.ODOM}"];
export const output = "{ERROR_TOPIC}";

const refs = new Map<number, number[]>();
const speeds = new Map<number, number>();  // odometry v by stamp
const wheels = new Map<number, number>();  // w_r + w_l by stamp
let radius: number | undefined;

function ns(s: any): number {{
  return s.sec * 1e9 + (s.nanosec ?? s.nsec ?? 0);
}}

function keep<T>(m: Map<number, T>, t: number, v: T): void {{
  m.set(t, v);
  if (m.size > 256) m.delete(m.keys().next().value as number);
}}

function measure(t: number): void {{
  const v = speeds.get(t), w = wheels.get(t);
  if (radius === undefined && v !== undefined && w !== undefined && Math.abs(w) >= 1) {{
    radius = (2 * v) / w;
  }}
}}

export default function script(event: Event): Output | undefined {{
  const m: any = event.message;
  const t = ns(m.header.stamp);
  if (event.topic === "{c.WHEEL_REFERENCE}") {{
    keep(refs, t, [m.points[0].positions[0], m.points[0].positions[1]]);
    return undefined;
  }}
  if (event.topic === "{c.ODOM}") {{
    keep(speeds, t, m.twist.twist.linear.x);
    measure(t);
    return undefined;
  }}
  keep(wheels, t, m.velocity[0] + m.velocity[1]);
  measure(t);
  const r = refs.get(t);
  if (r === undefined || radius === undefined) return undefined;
  return {{
    right_mm: 1e3 * radius * (r[0] - m.position[0]),
    left_mm: 1e3 * radius * (r[1] - m.position[1]),
  }};
}}
"""


def _series(value: str, label: str, color: str, dashed: bool = False) -> Any:
    import foxglove.layouts as fl

    return fl.PlotSeries(value=value, label=label, color=color, timestamp_method="headerStamp",
                         line_style="dashed" if dashed else None)


def _plot(title: str, series: list[Any], **config: Any) -> Any:
    import foxglove.layouts as fl

    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series, show_legend=True,
                                                          **config))


def _pair(title: str, right: str, left: str, ref_right: str | None = None,
          ref_left: str | None = None) -> Any:
    s = [_series(right, "right", RIGHT)]
    if ref_right:
        s.append(_series(ref_right, "ref right", RIGHT, dashed=True))
    s.append(_series(left, "left", LEFT))
    if ref_left:
        s.append(_series(ref_left, "ref left", LEFT, dashed=True))
    return _plot(title, s)


SCENE_TOPICS = (c.SCENE_CHAIR, c.SCENE_REFERENCE)


def scene_panel() -> Any:
    """The 3D panel: the scene's markers in ``odom``, seen from above and behind."""
    import foxglove.layouts as fl

    return fl.ThreeDeePanel(title="3D: the chair, its path, the reference path (odom)",
                            config=fl.ThreeDeeConfig(
        follow_tf=c.ODOM_FRAME, fixed_frame=c.ODOM_FRAME, follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(distance=14.0, phi=50.0, theta_offset=-90.0,
                                            target=(8.0, 0.0, 0.0), perspective=True),
        topics={t: fl.BaseRendererRosMarkerTopicSettings(visible=True) for t in SCENE_TOPICS},
        layers={"grid": fl.BaseRendererGridLayerSettings()}))


def teleop_panel() -> Any:
    """Foxglove's Teleop panel on ``/epw/cmd_vel`` (free-drive mode: ``-p mode:=cmd_vel``)."""
    import foxglove.layouts as fl

    return fl.TeleopPanel(title=f"drive ({c.CMD_VEL}, free-drive mode)", config=fl.TeleopConfig(
        topic=c.CMD_VEL, publish_rate=10.0,
        up_button=fl.TeleopButton(field="linear-x", value=1.0),
        down_button=fl.TeleopButton(field="linear-x", value=-0.5),
        left_button=fl.TeleopButton(field="angular-z", value=0.5),
        right_button=fl.TeleopButton(field="angular-z", value=-0.5),
        stop_button=fl.TeleopButton(field="linear-x", value=0.0),
        auto_send_stop_on_release=True))


def stop_panel() -> Any:
    """A button calling the plant's safe stop."""
    import foxglove.layouts as fl

    return fl.ServiceCallPanel(title="safe stop", config=fl.ServiceCallConfig(
        service_name=c.SAFE_STOP, request_payload="{}", button_text="STOP",
        button_color="#c53030", button_tooltip="active short circuit, then the parking brake",
        timeout_seconds=5.0))


def build() -> Any:
    """The layout (a ``foxglove.layouts.Layout``)."""
    import foxglove.layouts as fl

    ws, ref, rv, lv = c.WHEEL_STATES, c.WHEEL_REFERENCE, c.RIGHT_MOTOR_VOLTAGE, \
        c.LEFT_MOTOR_VOLTAGE
    point = f"{ref}.points[0]"
    angles = _pair("wheel angle α vs reference (rad)", f"{ws}.position[0]",
                   f"{ws}.position[1]", f"{point}.positions[0]", f"{point}.positions[1]")
    speeds = _pair("wheel speed ω vs reference (rad/s)", f"{ws}.velocity[0]",
                   f"{ws}.velocity[1]", f"{point}.velocities[0]", f"{point}.velocities[1]")
    error = _plot("tracking error S_ref − S (mm)", [
        fl.PlotSeries(value=f"{ERROR_TOPIC}.right_mm", label="right", color=RIGHT),
        fl.PlotSeries(value=f"{ERROR_TOPIC}.left_mm", label="left", color=LEFT)])
    volts = _plot("v_d, v_q (V)", [
        _series(f"{rv}.vector.x", "v_d right", RIGHT, dashed=True),
        _series(f"{rv}.vector.y", "v_q right", RIGHT),
        _series(f"{lv}.vector.x", "v_d left", LEFT, dashed=True),
        _series(f"{lv}.vector.y", "v_q left", LEFT)])
    iq = _pair("i_q (A)", f"{c.RIGHT_MOTOR_CURRENT}.vector.y", f"{c.LEFT_MOTOR_CURRENT}.vector.y")
    path = _plot("path (x, y) in odom (m)", [
        fl.PlotSeries(value=f"{c.ODOM}.pose.pose.position.y", label="y", color=RIGHT)],
        x_axis_val="custom", x_axis_path=fl.PlotXAxisPath(value=f"{c.ODOM}.pose.pose.position.x"),
        axis_scales_mode="lockedScales", x_axis_label="x (m)", y_axis_label="y (m)")
    steer = _plot("steering δ (rad, > 0 turns left)", [
        _series(f"{c.STEERING_STATE}.vector.x", "δ taken", "#4a5568", dashed=True),
        _series(f"{c.STEERING_STATE}.vector.y", "δ shaped", "#2f855a")])
    diag = fl.RawMessagesPanel(title="drive state (/diagnostics)", config=fl.RawMessagesConfig(
        topic_path=f'{c.DIAGNOSTICS}.status[:]{{name=="epw_plant"}}'))

    def row(*panels: Any) -> Any:
        return fl.SplitContainer(direction="row",
                                 items=[fl.SplitItem(content=p) for p in panels])

    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=row(angles, speeds, error)),
        fl.SplitItem(content=row(volts, iq, steer)),
        fl.SplitItem(content=row(path, diag)),
    ])
    operator = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=scene_panel(), proportion=3),
        fl.SplitItem(content=row(teleop_panel(), stop_panel()), proportion=1),
    ])
    return fl.Layout(
        content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(content=plots, proportion=3),
            fl.SplitItem(content=operator, proportion=2),
        ]),
        user_scripts={"tracking_error": fl.UserScript(name="tracking error (mm)",
                                                      source_code=TRACKING_ERROR_SCRIPT)},
    )


def layout_json() -> str:
    """The layout as the JSON text shipped (indented, a final newline)."""
    return json.dumps(json.loads(build().to_json()), indent=2, ensure_ascii=False) + "\n"


_TOPIC = re.compile(r"^(/[A-Za-z0-9_/]+?)(?=\.|\{|$)")


def topics_used(doc: Any) -> set[str]:
    """The ROS topics a layout document's message paths name (not the scripts' outputs)."""
    out: set[str] = set()

    def walk(x: Any) -> None:
        if isinstance(x, dict):
            for k, v in x.items():
                if k == "topics" and isinstance(v, dict):  # (a 3D panel's, by name)
                    out.update(t for t in v if t.startswith("/"))
                elif k in ("value", "topicPath", "topic") and isinstance(v, str):
                    m = _TOPIC.match(v)
                    if m and not m.group(1).startswith("/foxglove_script/"):
                        out.add(m.group(1))
                else:
                    walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    walk(doc)
    return out


if __name__ == "__main__":
    import sys

    sys.stdout.write(layout_json())
