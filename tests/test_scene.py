"""The 3D scene (:mod:`epw_plant.scene`): markers sized from Table 1 at the chair's pose, their
CDR read back by rclpy, the reference path, the cap on a path; a SIL run's bag holds them;
the report draws them from above."""

from __future__ import annotations

import math
import struct

import pytest

from epw_msgs_py import contract as c
from epw_msgs_py.codec.markers import (
    CUBE,
    CYLINDER,
    LINE_STRIP,
    Marker,
    encode_marker_array,
    pack_points,
)
from epw_plant.params import EPWParams
from epw_plant.scene import (
    BODY_HEIGHT,
    WHEEL_WIDTH,
    ChairScene,
    ChairShape,
    PathTrace,
    ReferencePose,
    ReferenceScene,
    chair_markers,
    chair_outline,
    path_marker,
    scene_every,
)


def deserialize(data: bytes):
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    return deserialize_message(data, MarkerArray)


def test_the_chair_is_sized_from_table_1_at_its_pose():
    p = EPWParams()
    shape = ChairShape.of(p)
    body, right, left = chair_markers(shape, 2.0, 1.0, math.pi / 2)  # facing +y
    assert (body.type, right.type, left.type) == (CUBE, CYLINDER, CYLINDER)
    assert body.scale == pytest.approx((p.l, p.L - WHEEL_WIDTH, BODY_HEIGHT))
    assert right.scale == left.scale == pytest.approx((2 * p.R, 2 * p.R, WHEEL_WIDTH))
    # facing +y the right wheel (y = -L/2 of base_link) is at +x of odom
    assert right.position == pytest.approx((2.0 + p.L / 2, 1.0, p.R))
    assert left.position == pytest.approx((2.0 - p.L / 2, 1.0, p.R))
    assert body.position == pytest.approx((2.0, 1.0 + p.l / 2 - p.R,
                                           p.R / 2 + BODY_HEIGHT / 2))
    qx, qy, qz, qw = body.orientation
    assert 2 * math.atan2(qz, qw) == pytest.approx(math.pi / 2) and qx == qy == 0
    # a wheel's axis (the cylinder's z) lies along the axle, odom's x when facing +y
    x, y, z, w = right.orientation
    axis = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    assert [abs(a) for a in axis] == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)
    outline = chair_outline(shape, 0.0, 0.0, 0.0)
    assert len(outline) == 3 and all(len(r) == 5 and r[0] == r[-1] for r in outline)
    xs = [px for px, _ in outline[0]]
    assert (min(xs), max(xs)) == pytest.approx((-p.R, p.l - p.R))


def test_the_cdr_is_what_rclpy_reads():
    shape = ChairShape.of(EPWParams())
    markers = [*chair_markers(shape, 1.5, -0.25, 0.3),
               path_marker("path", [(0.0, 0.0, 0.0), (0.5, 0.01, 0.0), (1.0, 0.03, 0.0)],
                           (0.1, 0.2, 0.3, 1.0))]
    msg = deserialize(encode_marker_array(markers, 3_250_000_000, c.ODOM_FRAME))
    assert len(msg.markers) == 4
    for m, got in zip(markers, msg.markers):
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (3, 250_000_000)
        assert got.header.frame_id == "odom"
        assert (got.ns, got.id, got.type, got.action) == (m.ns, m.id, m.type, 0)
        p, o = got.pose.position, got.pose.orientation
        assert (p.x, p.y, p.z) == m.position and (o.x, o.y, o.z, o.w) == m.orientation
        assert (got.scale.x, got.scale.y, got.scale.z) == m.scale
        assert (got.color.r, got.color.g, got.color.b, got.color.a) == \
            pytest.approx(m.color, abs=1e-7)
        assert [(q.x, q.y, q.z) for q in got.points] == list(m.points)
        assert got.text == "" and not got.frame_locked and got.lifetime.sec == 0
    assert msg.markers[3].type == LINE_STRIP


def test_markers_at_every_alignment_and_packed_points_are_what_rclpy_reads():
    """Markers whose lengths shift the next one's alignment (ns of 1-8 characters, 0-3
    points), points as tuples or packed: rclpy reads every field back."""
    markers = []
    for i in range(12):
        pts = [(0.5 * i, -1.0 * j, 0.25) for j in range(i % 4)]
        markers.append(Marker("n" * (1 + i % 8), i, LINE_STRIP, (i, 2.0, 3.0),
                              (0.0, 0.0, 0.6, 0.8), (0.1 * i, 0.0, 0.0), (0.5, 0.25, 1.0, 1.0),
                              pack_points(pts) if i % 2 else pts))
    msg = deserialize(encode_marker_array(markers, 7_000_000_123, "map"))
    for m, got in zip(markers, msg.markers, strict=True):
        assert (got.ns, got.id, got.header.frame_id) == (m.ns, m.id, "map")
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (7, 123)
        assert got.pose.position.x == m.position[0] and got.scale.x == m.scale[0]
        want = [tuple(p) for p in struct.iter_unpack("<3d", m.points)] if isinstance(
            m.points, bytes) else list(m.points)
        assert [(q.x, q.y, q.z) for q in got.points] == want
        assert got.mesh_resource == "" and not got.mesh_use_embedded_materials


def _xs(packed: bytes) -> list[float]:
    return [p[0] for p in struct.iter_unpack("<3d", packed)]


def test_paths_keep_a_point_per_spacing_and_a_bounded_length():
    trace = PathTrace(spacing=0.05, limit=8)
    for k in range(11):  # 10 ms apart: one point per 50 ms, the newest always last
        pts = _xs(trace.add(k * 0.01, float(k), 0.0))
    assert pts == [0.0, 5.0, 10.0]
    for k in range(11, 101):
        pts = _xs(trace.add(k * 0.01, float(k), 0.0))
    assert len(pts) <= 8 and pts[0] == 0.0 and pts[-1] == 100.0
    assert trace.spacing > 0.05


def test_the_reference_pose_follows_the_wheel_speeds():
    ts, L = 0.001, 0.57
    ref = ReferencePose(L, ts)
    for _ in range(1000):  # 1 m/s straight for 1 s
        ref.step(1.0, 1.0)
    assert (ref.x, ref.y, ref.yaw) == pytest.approx((1.0, 0.0, 0.0))
    circle = ReferencePose(L, ts)
    v, w = 1.0, 0.5  # a circle of radius 2 m
    n = round(math.pi / w / ts)  # half of it
    for _ in range(n):
        circle.step(v + w * L / 2, v - w * L / 2)
    assert (circle.x, circle.y, circle.yaw) == pytest.approx((0.0, 4.0, math.pi), abs=2e-3)


def test_the_nodes_scenes_come_at_a_viewer_rate():
    assert scene_every(0.001) == 33 and scene_every(0.01) == 3 and scene_every(1.0) == 1
    chair = ChairScene(EPWParams(), 0.001, c.ODOM_FRAME)
    assert [k for k in range(100) if chair.due(k)] == [0, 33, 66, 99]
    msg = deserialize(chair.payload(33, 33_000_000, (0.033, 0.0, 0.0)))
    assert [m.ns for m in msg.markers] == ["chair", "chair", "chair", "path"]
    ref = ReferenceScene(0.57, 0.001, c.ODOM_FRAME)
    frames = [ref.step(j, j * 1_000_000, 1.0, 1.0) for j in range(67)]
    assert [j for j, f in enumerate(frames) if f is not None] == [0, 33, 66]
    last = deserialize(frames[66]).markers[0]
    assert last.ns == "reference" and last.points[-1].x == pytest.approx(0.066)


def test_a_sil_run_records_the_scene_and_the_report_draws_it(tmp_path):
    from epw_analysis.load import analyze_bag
    from epw_analysis.plots import scene_figure
    from epw_bag.opener import open_bag
    from epw_msgs_py import codec
    from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env

    scenario = tmp_path / "s.yaml"
    scenario.write_text("duration: 1.0\n")
    bag, logs = tmp_path / "bag", tmp_path / "logs"
    with SilRun(SilConfig(scenario=scenario, bag=bag), logs,
                sil_env(logs, next_domain())) as sil:
        codes = sil.wait(timeout=120)
    assert codes["plant"] == 0, sil.log("plant")[-2000:]
    with open_bag(bag) as b:
        assert b.topics[c.SCENE_CHAIR].type == "visualization_msgs/msg/MarkerArray"
        odom = {codec.stamp_ns(d): d for _, _, d in b.messages([c.ODOM])}
        chair = list(b.messages([c.SCENE_CHAIR]))
        refs = list(b.messages([c.SCENE_REFERENCE]))
    assert len(chair) == len(refs) == 31  # samples 0, 33, ..., 990 of 0..1000
    _t, lt, data = chair[-1]
    msg = deserialize(data)
    stamp = msg.markers[0].header.stamp
    t = stamp.sec * 10**9 + stamp.nanosec
    assert lt == t == 990_000_000 and t in odom
    from rclpy.serialization import deserialize_message

    pose = deserialize_message(odom[t], c.topic(c.ODOM).msg_class).pose.pose.position
    right = msg.markers[1].pose.position
    assert (right.x, right.y) == pytest.approx((pose.x, pose.y - EPWParams().L / 2), abs=1e-3)
    path = msg.markers[3]
    assert path.ns == "path" and path.points[-1].x == pytest.approx(pose.x)
    run = analyze_bag(bag)
    assert run.ref_path_xy is not None and run.path_xy is not None
    assert run.ref_path_xy[-1, 1] == pytest.approx(run.path_xy[-1, 1], abs=5e-3)
    png = scene_figure([run], tmp_path)
    assert png is not None and png.stat().st_size > 10_000
