"""What the recorder's Foxglove scene costs per update: built afresh against remembered parts.

The recorder turns every ground truth (10 Hz of simulation time, so every tick of the paper's
scenarios) into one ``foxglove.SceneUpdate`` carrying the whole scene, so that Foxglove shows
everything after a seek. Most of a scene does not change from one update to the next (the
obstacle prisms, a parked truck, the watcher's map on most ticks); ``Fragments`` keeps those
parts encoded. Both variants build the same bytes (tested in tests/analysis/test_foxglove.py);
this prints what each costs on the messages of a real ``paper_static`` run (recorded here
first, composed placement), per scene and per simulated second, best of ``--repeat``.

    .venv/bin/python benchmarks/bench_scene.py [--repeat R]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from bus_schemas import codec  # noqa: E402
from bus_schemas import messages as m  # noqa: E402
from pushwatch.recording.mcap_reader import iter_messages  # noqa: E402
from pushwatch.viz.scene import _ENCODER, Fragments, scene_update  # noqa: E402

SCENARIO = "paper_static"


def record(path: Path) -> None:
    subprocess.run(
        [
            sys.executable, "-m", "pushwatch", "run", SCENARIO, "--no-progress",
            "--placement=composed", "--record", str(path),
        ],
        check=True, capture_output=True, cwd=ROOT,
    )  # fmt: skip


def inputs(path: Path) -> list[tuple[m.WorldDescription, m.GroundTruth, m.Perception | None]]:
    """Each ground truth with the run's world and the latest perception before it."""
    world: m.WorldDescription | None = None
    perception: m.Perception | None = None
    out = []
    for msg in iter_messages(path):
        if msg.topic.endswith("/world"):
            world = codec.decode(m.WorldDescription, msg.payload)
        elif msg.topic.endswith("/perception"):
            perception = codec.decode(m.Perception, msg.payload)
        elif msg.topic.endswith("/truth/state") and world is not None:
            out.append((world, codec.decode(m.GroundTruth, msg.payload), perception))
    return out


def seconds(scenes: list[tuple[m.WorldDescription, m.GroundTruth, m.Perception | None]],
            remembered: bool) -> float:  # fmt: skip
    fragments = Fragments() if remembered else None
    started = time.perf_counter()
    for world, truth, perception in scenes:
        _ENCODER.encode(scene_update(world, truth, perception, fragments))
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        record(path)
        scenes = inputs(path)
    if not scenes:
        sys.exit("bench_scene: the recording holds no ground truth")
    sim_s = scenes[-1][1].sim_time_ns / 1e9
    best = {"afresh": float("inf"), "remembered": float("inf")}
    for _ in range(args.repeat):  # the variants take turns: the machine is shared
        for label in best:
            best[label] = min(best[label], seconds(scenes, label == "remembered"))
    table = Table(title=f"{SCENARIO}: {len(scenes)} scenes in {sim_s:.0f} s sim")
    for column in ("parts", "ms / scene", "ms / sim s", "vs afresh"):
        table.add_column(column, justify="right")
    for label, total in best.items():
        table.add_row(
            label,
            f"{1000 * total / len(scenes):.3f}",
            f"{1000 * total / sim_s:.2f}",
            f"{total / best['afresh']:.2f}×",
        )
    Console().print(table)


if __name__ == "__main__":
    main()
