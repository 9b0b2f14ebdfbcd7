"""pushwatch beside the peer a user would pick instead: whole processes, timed from outside.

For the same simulated seconds of the paper's static-target scenario (as long as the team
takes to deliver, learnt from one harness run before timing), side by side in one run,
alternating, medians:

* ``pushwatch run paper_static`` as a user types it (recording on), in both placements:
  ``processes`` (five OS processes, the default) and ``composed`` (every node in one process
  over one Zenoh session); also composed without recording;
* the one-process harness (tests/harness/closed_loop.py: the same world and tick functions,
  no bus, no recording);
* ir-sim (PyPI ``ir-sim``, ``pip install -e '.[bench]'``) with a comparable world: three
  differential-drive robots at the scenario's start poses driving to the truck, the watcher
  with the scenario's 72-ray lidar, the pushers with its 5-ray front fan, the scenario's
  obstacle, the scenario's control step (0.1 s), no display.

Wall time is the whole process (interpreter start, imports, start-up, the run, shutdown) —
what a user waits for, with the project's bytecode cached as on a user's second run
(benchmarks/bytecode.py). The pushwatch rows also give the real-time factor while stepping, from
their own ``--json`` report.

    .venv/bin/python benchmarks/bench_peer.py [--repeat N]
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.table import Table

from benchmarks.bytecode import compile_tree
from bus_schemas.scenario import load
from pushwatch.launch.report import last_report

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "paper_static"


def delivery_time_s() -> float:
    """How long paper_static takes to deliver (seed 0): every row simulates this long.

    Learnt from the strategy itself (one harness run, the same tick functions as the bus run)
    rather than written down, so a change of the strategy's pace cannot leave the peer
    simulating other seconds than pushwatch does.
    """
    from tests.harness.closed_loop import run

    result = run(load(SCENARIO), 0)
    assert result.success, result.row()
    return result.sim_time_s


@dataclass
class Row:
    label: str
    command: list[str]
    walls: list[float] = field(default_factory=list)
    rtfs: list[float] = field(default_factory=list)


def pushwatch(placement: str, record: Path | None) -> list[str]:
    rec = ["--record", str(record)] if record else ["--no-record"]
    return [
        sys.executable, "-m", "pushwatch", "run", SCENARIO, "--no-progress", "--json",
        f"--placement={placement}", *rec,
    ]  # fmt: skip


def harness() -> list[str]:
    return [sys.executable, "-m", "tests.harness.closed_loop", SCENARIO]


def irsim_world(folder: Path) -> Path:
    """An ir-sim world with the scenario's robots, sensors, obstacle and step."""
    sc = load(SCENARIO)
    r, s, w, pl, pr = (
        sc.robot,
        sc.sensors,
        sc.robots.watcher,
        sc.robots.pusher_l,
        sc.robots.pusher_r,
    )
    heading = 1.25  # towards the truck: every robot drives for the whole run
    obstacles = "\n".join(
        f"  - shape: {{name: 'rectangle', length: {o.width_m}, width: {o.height_m}}}\n"
        f"    state: [{o.x_m}, {o.y_m}, {o.theta_rad}]"
        for o in sc.obstacles
    )
    speed = r.phi_max_radps * r.wheel_radius_m
    text = f"""world:
  height: 22
  width: 14
  offset: [-4, -3]
  step_time: {1.0 / sc.sim.control_hz}
  sample_time: {1.0 / sc.sim.control_hz}

robot:
  - kinematics: {{name: 'diff'}}
    shape: {{name: 'circle', radius: {r.radius_m}}}
    state: [{w.x_m}, {w.y_m}, {heading}]
    goal: [{sc.truck.x_m}, {sc.truck.y_m}, 0]
    vel_max: [{speed}, 1.0]
    behavior: {{name: 'dash'}}
    sensors:
      - name: 'lidar2d'
        range_min: 0
        range_max: {s.lidar_range_m}
        angle_range: 6.2832
        number: {s.lidar_rays}
  - number: 2
    distribution: {{name: 'manual'}}
    kinematics: {{name: 'diff'}}
    shape: {{name: 'circle', radius: {r.radius_m}}}
    state: [[{pl.x_m}, {pl.y_m}, {heading}], [{pr.x_m}, {pr.y_m}, {heading}]]
    goal: [[4.0, 14.0, 0], [7.0, 14.0, 0]]
    vel_max: [{speed}, 1.0]
    behavior: {{name: 'dash'}}
    sensors:
      - name: 'lidar2d'
        range_min: 0
        range_max: {s.box_range_m}
        angle_range: {s.box_fov_rad}
        number: {s.box_rays}

obstacle:
{obstacles}
"""
    path = folder / "pushwatch_peer.yaml"
    path.write_text(text)
    return path


def irsim(world: Path, sim_s: float) -> list[str]:
    steps = round(sim_s * load(SCENARIO).sim.control_hz)
    script = (
        "import irsim\n"
        f"env = irsim.make({str(world)!r}, display=False, log_level='ERROR')\n"
        f"for _ in range({steps}):\n"
        "    env.step()\n"
        "env.end(0)\n"
    )
    return [sys.executable, "-c", script]


def timed(row: Row, sim_s: float) -> None:
    started = time.perf_counter()
    out = subprocess.run(row.command, capture_output=True, text=True, cwd=ROOT, check=False)
    wall = time.perf_counter() - started
    if out.returncode != 0:
        raise SystemExit(f"{row.label} failed ({out.returncode}): {out.stderr[-2000:]}")
    row.walls.append(wall)
    if "--json" in row.command:
        report = last_report(out.stdout)
        assert abs(report.sim_time_s - sim_s) < 1e-9, report  # the same seconds as the peer
        if report.real_time_factor is not None:
            row.rtfs.append(report.real_time_factor)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    compile_tree()  # every row reads cached bytecode, as a user's second run does
    sim_s = delivery_time_s()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows = [
            Row("pushwatch run, processes, recording", pushwatch("processes", folder / "p.mcap")),
            Row("pushwatch run, composed, recording", pushwatch("composed", folder / "c.mcap")),
            Row("pushwatch run, composed, no recording", pushwatch("composed", None)),
            Row("one-process harness (no bus)", harness()),
        ]
        peer = importlib.util.find_spec("irsim") is not None
        if peer:
            rows.append(Row("ir-sim 3 robots, lidar (peer)", irsim(irsim_world(folder), sim_s)))
        for _ in range(args.repeat):  # alternating: a noisy minute hurts every row alike
            for row in rows:
                timed(row, sim_s)
    table = Table(title=f"{SCENARIO}: {sim_s:.1f} simulated seconds, median of {args.repeat}")
    table.add_column("whole process")
    table.add_column("wall s", justify="right")
    table.add_column("min–max", justify="right")
    table.add_column("RTF stepping", justify="right")
    table.add_column("× faster than ir-sim", justify="right")
    ref = statistics.median(rows[-1].walls) if peer else None
    for row in rows:
        wall = statistics.median(row.walls)
        rtf = f"{statistics.median(row.rtfs):.0f}" if row.rtfs else "–"
        ratio = f"{ref / wall:.2f}" if ref is not None else "–"
        spread = f"{min(row.walls):.2f}–{max(row.walls):.2f}"
        table.add_row(row.label, f"{wall:.2f}", spread, rtf, ratio)
    Console(width=120).print(table)
    if not peer:
        print("ir-sim is not installed: pip install -e '.[bench]' for the peer row")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
