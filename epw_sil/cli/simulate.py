"""Run a scenario in-process (the nodes' core code, no middleware) and record it as a rosbag2 bag.

    epw-simulate [--scenario FILE] [--controller {fsmc,smc,ifsmc}] [--inertia-scale X]
                 [--ts SECONDS] [--encoder-lines N] [--delay-samples D]
                 [--accel-filter-tau S] [--delay-compensation D]
                 [--out DIR] [--compression {zstd,lz4,none}] [--no-bag]

Writes every contract topic at every control step (log time = simulation time) into ``DIR``
(default ``bags/offline_<controller>_<date>``), prints the summary table and saves it under
``DIR/report/``. Bad input ends the run with one message, exit code 2, and no bag.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from epw_controller.smc import KINDS
from epw_core.errors import EpwError
from epw_core.scenario_file import ScenarioError
from epw_sim.metrics import MetricsAccumulator, format_table
from epw_sim.offline import RunResult, StepRecord, run
from epw_sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]  # the checkout (bags/ beside it)


class UsageError(EpwError):
    """A command-line value that cannot be used."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="epw-simulate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, help="scenario YAML merged over the paper's")
    ap.add_argument("--controller", choices=KINDS, help="robust term (default: file)")
    ap.add_argument("--inertia-scale", type=float, help="scale of Je in the plant only")
    ap.add_argument("--ts", type=float, help="sample period (s)")
    ap.add_argument("--encoder-lines", type=int, metavar="N",
                    help="sensors.encoder_lines: motor encoder lines, x4 (0 = exact)")
    ap.add_argument("--delay-samples", type=int, metavar="D",
                    help="sensors.delay_samples: the drive's computation delay")
    ap.add_argument("--accel-filter-tau", type=float, metavar="S",
                    help="controller.accel_filter_tau: low-pass of the e'' estimate (s)")
    ap.add_argument("--delay-compensation", type=int, metavar="D",
                    help="controller.delay_compensation: samples the law predicts over")
    ap.add_argument("--out", type=Path, help="bag folder to create (must not exist)")
    ap.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    ap.add_argument("--no-bag", action="store_true", help="simulate and report only")
    ap.add_argument("--controller-lost-at", type=float, metavar="T",
                    help="no command reaches the drive from T s on (its watchdog acts)")
    ap.add_argument("--quiet", action="store_true", help="no summary table on stdout")
    return ap.parse_args(argv)


def build_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario with the command-line overrides."""
    scn = load_scenario(args.scenario)
    sensors = {k: v for k, v in (("encoder_lines", args.encoder_lines),
                                 ("delay_samples", args.delay_samples)) if v is not None}
    ctl = {k: v for k, v in (("accel_filter_tau", args.accel_filter_tau),
                             ("delay_compensation", args.delay_compensation)) if v is not None}
    return scn.with_overrides(
        controller=args.controller, inertia_scale=args.inertia_scale, ts=args.ts,
        sensors=sensors, controller_params=ctl,
    )


def default_out(scn: Scenario) -> Path:
    stamp = time.strftime("%Y_%m_%d-%H_%M_%S")
    return ROOT / "bags" / f"offline_{scn.controller.kind}_{stamp}"


class BagSink:
    """Writes every sample's messages; created only once the input is known to be good.

    Payloads come from ``epw_msgs_py.codec``, the encoders the nodes publish with (zeroed CDR
    padding), so an offline bag and a lockstep SIL bag hold the same bytes.
    """

    def __init__(self, out: Path, compression: str) -> None:
        from epw_bag.writer import Rosbag2Writer
        from epw_msgs_py import codec
        from epw_msgs_py import contract as c

        self.codec = codec
        self.writer = Rosbag2Writer(out, compression=compression, discard_on_error=True)
        self.steering = c.STEERING_ANGLE
        self.topics = [
            *codec.PLANT_PAYLOAD_TOPICS, c.STEERING_ANGLE, *codec.REFERENCE_PAYLOAD_TOPICS,
            *codec.COMMAND_PAYLOAD_TOPICS, *codec.VOLTAGE_PAYLOAD_TOPICS,
        ]
        for name in self.topics:
            spec = c.topic(name)
            self.writer.add_topic(name, spec.type_name, spec.offered_qos_profiles)

    def __call__(self, rec: StepRecord, ts_ns: int) -> None:
        w, t = self.codec, rec.t_ns
        write = self.writer.write
        for topic, data in zip(w.PLANT_PAYLOAD_TOPICS, w.plant_payloads(rec.out, t)):
            write(topic, data, t)
        write(self.steering, w.steering(t, rec.delta_cmd), t)
        refs = w.reference_payloads(
            rec.ref0, rec.ref1, t, ts_ns, rec.delta_cmd, rec.delta, rec.delta_rate
        )
        for topic, data in zip(w.REFERENCE_PAYLOAD_TOPICS, refs):
            write(topic, data, t)
        for topic, data in zip(w.COMMAND_PAYLOAD_TOPICS, w.command_payloads(rec.cmd, t)):
            write(topic, data, t)
        for topic, data in zip(w.VOLTAGE_PAYLOAD_TOPICS, w.voltage_payloads(rec.applied, t)):
            write(topic, data, t)


def simulate(
    scn: Scenario, sink: BagSink | None, controller_lost_at: float | None = None
) -> tuple[RunResult, MetricsAccumulator, float]:
    """Run ``scn`` streaming into ``sink``; returns result, metrics, wall time (s)."""
    metrics = MetricsAccumulator(window=max(1, round(0.005 / scn.ts)))
    R = scn.params.R
    ts_ns = scn.ts_ns

    def on_step(rec: StepRecord) -> None:
        o = rec.truth  # the true tracking error (the bag holds what the sensors measured)
        metrics.add(
            o.t,
            (o.wheel_angle[0] * R, o.wheel_angle[1] * R),
            (rec.ref0[0][0] * R, rec.ref0[0][1] * R),
            (o.wheel_speed[0] * R, o.wheel_speed[1] * R),
            (rec.ref0[1][0] * R, rec.ref0[1][1] * R),
            rec.applied.v_q,
            rec.applied.magnitude,
            o.i_d,
            o.i_q,
            o.cem,
        )
        if sink is not None:
            sink(rec, ts_ns)

    t0 = time.perf_counter()
    result = run(scn, on_step, controller_lost_at)
    return result, metrics, time.perf_counter() - t0


def report(scn: Scenario, result: RunResult, metrics: MetricsAccumulator, wall: float) -> dict:
    """The summary as a JSON-able mapping."""
    a = result.audit
    return {
        "controller": scn.controller.kind,
        "inertia_scale": scn.inertia_scale,
        "ts_s": scn.ts,
        "duration_s": scn.duration,
        "steps": scn.n_steps,
        "wheels": metrics.summary(),
        "energy": {
            "input_J": a.e_in,
            "copper_J": a.e_copper,
            "friction_J": a.e_friction,
            "gravity_work_J": a.w_gravity,
            "kinetic_change_J": a.d_kinetic,
            "magnetic_change_J": a.d_magnetic,
            "residual_J": a.residual,
            "relative_residual": a.relative_residual,
        },
        "voltage_saturated_steps": result.saturation_count,
        "drive": {"state": result.drive.state.value, "fault": result.drive.fault_reason,
                  "fault_t": None if result.drive.fault_k is None
                  else result.drive.fault_k * scn.ts,
                  "held_t": None if result.drive.stopped_k is None
                  else result.drive.stopped_k * scn.ts},
        "wall_time_s": wall,
        "real_time_factor": scn.duration / wall if wall > 0 else float("inf"),
    }


def summary_text(rep: dict) -> str:
    """The summary table printed at the end of a run."""
    e = rep["energy"]
    extra = [
        ("controller", f"{rep['controller']} (inertia x{rep['inertia_scale']:g})"),
        ("energy in", f"{e['input_J']:.6g} J"),
        ("energy residual", f"{e['residual_J']:.3g} J ({e['relative_residual']:.2e})"),
        ("|V| saturated", f"{rep['voltage_saturated_steps']} steps"),
        ("drive", rep["drive"]["state"] + (f" (fault at {rep['drive']['fault_t']:.3f} s: "
                                           f"{rep['drive']['fault']})"
                                           if rep["drive"]["fault_t"] is not None else "")),
        ("wall time", f"{rep['wall_time_s']:.3f} s (x{rep['real_time_factor']:.1f} real time)"),
    ]
    return format_table(rep["wheels"], extra)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        scn = build_scenario(args)
        out = None if args.no_bag else (args.out or default_out(scn))
        if out is not None and out.exists():
            raise UsageError(f"--out {out}: already exists; choose a new folder")
    except (ScenarioError, UsageError) as exc:
        print(f"simulate.py: error: {exc}", file=sys.stderr)
        return 2
    sink = None if out is None else BagSink(out, args.compression)
    try:
        result, metrics, wall = simulate(scn, sink, args.controller_lost_at)
    except BaseException:
        if sink is not None:
            sink.writer.abort()
        raise
    if sink is not None:
        sink.writer.close()
    rep = report(scn, result, metrics, wall)
    text = summary_text(rep)
    if out is not None:
        rdir = out / "report"
        rdir.mkdir(parents=True, exist_ok=True)
        (rdir / "summary.json").write_text(json.dumps(rep, indent=2) + "\n")
        (rdir / "summary.txt").write_text(text + "\n")
    if not args.quiet:
        print(text)
        if out is not None:
            print(f"bag: {out}")
    if result.drive.state.value != "running":
        print(f"simulate.py: the drive ended in its safe state: {result.drive.fault_reason}",
              file=sys.stderr)
        return 4
    return 0


if __name__ == "__main__":
    sys.exit(main())
