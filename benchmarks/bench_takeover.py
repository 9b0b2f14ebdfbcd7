"""Taking a role over, over the bus: how long from a robot's loss to its role awarded, to the
new holder at work (docked / at the watcher's station), to the team re-formed, and how well
the formation pushes after; the same scenario without a fault as the baseline, in the same run.

    .venv/bin/python -m benchmarks.bench_takeover [--seed 0] [--placement composed] [--noise]

Lockstep runs (deterministic: one per case suffices for a seed); figures from the recordings.
The spare scenarios are paper_static's noiseless world, where the seed changes nothing;
``--noise`` gives every case noisy_static's sensor and pose noise (drawn from ``--seed``), so
seeds differ as they would on real sensors.
"""

from __future__ import annotations

import argparse
import secrets
import tempfile
from pathlib import Path

import msgspec

from bus_schemas.scenario import Scenario, checked, load
from pushwatch.analysis.takeover import takeover
from pushwatch.faults.writer import dumps_tables
from pushwatch.launch.spec import RunSpec
from tests.conftest import free_port
from tests.integration.runs import recorded_messages, run, spec_for

# k = 3: paper_static_3pushers with a spare behind (the k-pusher end-to-end tests' team), one
# pusher killed for good at 15 s (a plan of its own, written for the run: KILLED).
THREE_AND_A_SPARE = str(
    Path(__file__).resolve().parents[1] / "tests/integration/k_pushers/three_and_a_spare.toml"
)
KILLED = '[[rule]]\nname = "pusher_death"\nkill = {{ process = "{robot}", at_s = 15.0 }}\n'
PAIR = ("pusher_l", "pusher_r")
THREE = ("pusher_1", "pusher_2", "pusher_3")

# (scenario, plan, lost robot, its role, the start's pushers); plan None: the baseline;
# "killed:<robot>": KILLED for that robot
CASES: tuple[tuple[str, str | None, str, str, tuple[str, ...]], ...] = (
    ("paper_static_spare", None, "", "", PAIR),
    ("paper_static_spare", "spare_takes_watcher", "watcher", "watcher", PAIR),
    ("paper_static_spare", "spare_takes_pusher", "pusher_r", "pusher_2", PAIR),
    ("paper_static_two_spares", "two_deaths", "pusher_r", "pusher_2", PAIR),
    ("paper_static_two_spares", "spare_killed_docking", "spare_1", "pusher_2", PAIR),
    ("paper_static_two_spares", "partition_in_auction", "pusher_r", "pusher_2", PAIR),
    ("paper_static_spare", "watcher_killed_in_cut", "watcher", "watcher", PAIR),
    (THREE_AND_A_SPARE, "killed:pusher_2", "pusher_2", "pusher_2", THREE),
    (THREE_AND_A_SPARE, "killed:pusher_3", "pusher_3", "pusher_3", THREE),
)


def _s(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f}"


def _mm(value: float | None) -> str:
    return "–" if value is None else f"{value * 1000:.1f}"


def with_noise(scenario: str, folder: Path) -> str:
    """The scenario with noisy_static's ``[noise]`` table, as a file the launcher reads."""
    tables = msgspec.to_builtins(load(scenario))
    tables["noise"] = msgspec.to_builtins(load("noisy_static").noise)
    tables["name"] = f"{Path(scenario).stem}.noisy"  # a name, also for a scenario's path
    checked(msgspec.convert(tables, Scenario), f"{scenario} + noise")
    path = folder / f"{tables['name']}.toml"
    path.write_text(dumps_tables(tables, comment=f"bench_takeover: {scenario} with noise"))
    return str(path)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--placement", default="processes", choices=("processes", "composed"))
    parser.add_argument("--noise", action="store_true", help="noisy_static's sensor noise")
    args = parser.parse_args()
    print(
        "| scenario | plan | delivered | time to goal [s] | lost → awarded [s] | → at work [s] "
        "| → re-formed [s] | deviation after re-forming, mean / max [mm] | collisions |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for scenario, plan, lost, role, pushers in CASES:
            run_id = f"bench-takeover-{secrets.token_hex(3)}"
            path = Path(folder) / f"{run_id}.mcap"
            fields: dict[str, object] = {"seed": args.seed, "placement": args.placement}
            if plan is not None and plan.startswith("killed:"):
                written = Path(folder) / f"{plan.replace(':', '_')}.toml"
                written.write_text(KILLED.format(robot=plan.removeprefix("killed:")))
                fields["faults"] = str(written)
            elif plan is not None:
                fields["faults"] = plan
            world = with_noise(scenario, Path(folder)) if args.noise else scenario
            spec: RunSpec = spec_for(
                world, run_id, f"tcp/127.0.0.1:{free_port()}", recording_path=str(path),
                **fields,
            )  # fmt: skip
            report = run(spec).summary
            name = Path(scenario).stem if scenario.endswith(".toml") else scenario
            row = [name, plan or "(none)", "yes" if report.success else "no"]
            row.append(_s(report.sim_time_s))
            if plan is None:
                row += ["–", "–", "–", f"{_mm(report.mean_deviation_m)} / "
                        f"{_mm(report.max_deviation_m)} (whole run)"]  # fmt: skip
            else:
                messages = [(k, msg.payload) for k, msg in recorded_messages(path, run_id)]
                hz = 10
                if plan == "two_deaths":  # the second loss: the pusher's
                    messages = [
                        (k, p) for k, p in messages if not (k == "faults/sim" and b"watcher" in p)
                    ]
                if plan == "spare_killed_docking":  # the spare's loss: the second kill
                    messages = [
                        (k, p) for k, p in messages if not (k == "faults/sim" and b"pusher_" in p)
                    ]
                f = takeover(messages, lost, role, hz, pushers)
                row += [
                    _s(f.seconds(f.loss_tick, f.award_tick)),
                    _s(f.seconds(f.loss_tick, f.at_work_tick)),
                    _s(f.seconds(f.loss_tick, f.reformed_tick)),
                    f"{_mm(f.mean_deviation_after_m)} / {_mm(f.max_deviation_after_m)}",
                ]
            row.append(str(report.obstacle_collisions))
            print("| " + " | ".join(row) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
