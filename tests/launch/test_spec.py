"""The RunSpec: the `run` command line to a spec and back to argv, and the values it refuses."""

from __future__ import annotations

import string
from pathlib import Path

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bus_schemas.keys import ROBOTS
from bus_schemas.scenario import load
from pushwatch.cli import build_parser
from pushwatch.launch.launcher import Launch, child_commands, prepare, recording_path
from pushwatch.launch.spec import RunSpec, RunSpecError, command, from_args, to_argv


def parsed(argv: list[str]) -> RunSpec:
    """What the real command line makes of ``pushwatch <argv>``."""
    args = build_parser().parse_args(argv)
    assert args.command == "run"
    return from_args(args)


CLI_CASES = [
    ["run", "paper_static"],
    ["run", "paper_static", "--json", "--no-progress", "--no-record", "--seed", "3"],
    ["run", "wall", "--clock", "realtime", "--rate", "2.5", "--faults", "perception_loss_30"],
    ["run", "paper_static", "--restart", "never"],
    ["run", "my.toml", "--seed", "-2", "--record", "runs/mine.mcap", "--run-id", "r1",
     "--listen", "tcp/127.0.0.1:7447"],
]  # fmt: skip


@pytest.mark.parametrize("argv", CLI_CASES, ids=lambda a: " ".join(a[1:3]))
def test_cli_to_spec_to_argv_and_back_is_the_same_spec(argv: list[str]) -> None:
    spec = parsed(argv)
    assert parsed(to_argv(spec)) == spec
    assert to_argv(parsed(to_argv(spec))) == to_argv(spec)


def test_the_cli_reads_every_field() -> None:
    spec = parsed(
        ["run", "wall", "--clock", "realtime", "--rate", "2.5", "--seed", "4", "--faults", "p",
         "--record", "x.mcap", "--run-id", "r1", "--listen", "tcp/h:1", "--no-progress", "--json",
         "--restart", "never"]
    )  # fmt: skip
    assert spec == RunSpec(
        scenario="wall", seed=4, clock="realtime", rate=2.5, faults="p", record=True,
        recording_path="x.mcap", run_id="r1", listen="tcp/h:1", progress=False, json_report=True,
        restart="never",
    )  # fmt: skip
    assert parsed(["run", "wall", "--no-record"]).record is False


def test_the_spec_defaults_are_the_command_lines() -> None:
    assert parsed(["run", "paper_static"]) == RunSpec(scenario="paper_static")


def test_argv_of_a_spec() -> None:
    spec = RunSpec(
        scenario="paper_static", seed=3, faults="/p.toml", record=False, progress=False,
        json_report=True,
    )  # fmt: skip
    assert to_argv(spec) == [
        "run", "paper_static", "--seed=3", "--clock=lockstep", "--rate=1.0", "--faults=/p.toml",
        "--no-record", "--no-progress", "--json",
    ]  # fmt: skip
    assert command(spec, python="py")[:4] == ["py", "-m", "pushwatch", "run"]
    recorded = RunSpec(scenario="x", recording_path="-odd.mcap", run_id="-r", rate=2)
    assert to_argv(recorded)[2:] == [
        "--seed=0", "--clock=lockstep", "--rate=2.0", "--run-id=-r", "--record=-odd.mcap"
    ]  # fmt: skip
    assert parsed(to_argv(recorded)) == recorded  # a value starting with '-' stays a value


_value = st.text(st.characters(exclude_characters="\0"), min_size=1)  # argv holds no NUL
_text = _value.filter(lambda t: not t.startswith("-"))
_chunk = st.text(string.ascii_letters + string.digits + "_.-", min_size=1)
_maybe = st.one_of(st.none(), _value)


@st.composite
def specs(draw: st.DrawFn) -> RunSpec:
    record = draw(st.booleans())
    return RunSpec(
        scenario=draw(_text),
        seed=draw(st.integers(-(2**63), 2**63)),
        clock=draw(st.sampled_from(["lockstep", "realtime"])),
        rate=draw(st.floats(min_value=1e-9, allow_infinity=True, allow_nan=False)),
        faults=draw(_maybe),
        record=record,
        recording_path=draw(_maybe) if record else None,
        run_id=draw(st.one_of(st.none(), _chunk)),
        listen=draw(_maybe),
        progress=draw(st.booleans()),
        json_report=draw(st.booleans()),
        restart=draw(st.sampled_from(["on-failure", "never"])),
    )


@given(specs())
def test_any_spec_survives_its_argv(spec: RunSpec) -> None:
    assert parsed(to_argv(spec)) == spec


@pytest.mark.parametrize(
    ("fields", "message", "decoded"),
    [
        ({"rate": 0.0}, "rate must be a number > 0", None),
        ({"rate": float("nan")}, "rate must be a number > 0", None),
        ({"clock": "fast"}, "clock must be one of lockstep, realtime, got 'fast'",
         "Invalid enum value 'fast' - at `$.clock`"),
        ({"seed": "3"}, "seed must be a whole number, got '3'",
         "Expected `int`, got `str` - at `$.seed`"),
        ({"run_id": "a/b"}, "run_id: 'a/b' is not a valid key chunk", None),
        ({"record": False, "recording_path": "x.mcap"}, "given, but record is off", None),
        ({"faults": ""}, "faults must be a non-empty string", None),
        ({"listen": "tcp/\0"}, "listen must be a non-empty string without NUL", None),
        ({"scenario": "-x.toml"}, "for such a file write ./-x.toml", None),
        ({"restart": "always"}, "restart must be one of on-failure, never, got 'always'",
         "Invalid enum value 'always' - at `$.restart`"),
        ({"progress": "no"}, "progress must be true or false",
         "Expected `bool`, got `str` - at `$.progress`"),
    ],
)  # fmt: skip
def test_a_bad_value_is_refused_with_a_clear_message(
    fields: dict[str, object], message: str, decoded: str | None
) -> None:
    values: dict[str, object] = {"scenario": "paper_static", **fields}
    with pytest.raises(RunSpecError) as err:
        RunSpec(**values)  # type: ignore[arg-type]
    assert str(err.value).startswith("run spec: ") and message in str(err.value)
    with pytest.raises(msgspec.ValidationError) as invalid:
        msgspec.convert(values, RunSpec)  # a spec decoded from data is checked the same way
    assert (decoded or message) in str(invalid.value)


def test_an_unknown_field_is_refused() -> None:
    with pytest.raises(msgspec.ValidationError, match="unknown field `sede`"):
        msgspec.convert({"scenario": "paper_static", "sede": 3}, RunSpec)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--rate", "0"], "argument --rate: must be > 0"),
        (["--rate", "fast"], "argument --rate: 'fast' is not a number"),
        (["--run-id", "a/b"], "argument --run-id: 'a/b' is not a valid key chunk"),
        (["--clock", "fast"], "argument --clock: invalid choice: 'fast'"),
        (["--record", "x.mcap", "--no-record"], "not allowed with argument"),
    ],
)
def test_the_command_line_refuses_bad_values(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        parsed(["run", "paper_static", *argv])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


# ---- what the launcher makes of a spec


def test_the_launcher_fills_in_what_the_spec_leaves_open() -> None:
    launch = prepare(RunSpec(scenario="scenarios/wall.toml"), load("wall"))
    assert launch.run_id.startswith("run-") and launch.endpoint.startswith("tcp/127.0.0.1:")
    assert launch.recording == Path("runs") / f"wall-{launch.run_id}.mcap"
    given_ = prepare(
        RunSpec(scenario="wall", run_id="r1", listen="tcp/h:1", record=False), load("wall")
    )
    assert (given_.run_id, given_.endpoint, given_.recording) == ("r1", "tcp/h:1", None)
    assert recording_path(RunSpec(scenario="wall", recording_path="a.mcap"), "r") == Path("a.mcap")


def test_the_launcher_starts_one_agent_per_robot_of_the_team() -> None:
    spec = RunSpec(scenario="paper_static_spare", record=False)
    launch = prepare(spec, load("paper_static_spare"))
    assert launch.robots == ("watcher", "pusher_l", "pusher_r", "spare_1")
    cmds = child_commands(launch, "tcp/127.0.0.1:2")
    agents = {name: argv[:3] for name, argv in cmds.items() if argv[0] == "agent"}
    assert agents == {robot: ["agent", robot, "paper_static_spare"] for robot in launch.robots}
    assert list(cmds) == ["sim", *launch.robots]  # the agents after the simulator, in order


# What the children received before the spec existed (from `git show 262b6d6`'s launcher): a
# child learns its run from this argv. One addition since: the simulator also waits for the
# launcher's token before tick 0 (routers open in 2 ms now; the launcher missed the first events).
FAULTED_CHILDREN = {
    "recorder": [
        "record", "runs/x.mcap", "--run-id", "r1", "--connect", "tcp/127.0.0.1:1111",
        "--scenario", "paper_static", "--meta", "seed=3", "--meta", "clock=realtime",
        "--faults", "/abs/plan.toml",
    ],
    "sim": [
        "sim", "paper_static", "--run-id", "r1", "--connect", "tcp/127.0.0.1:1111",
        "--faults", "/abs/plan.toml", "--fault-seed", "3", "--fault-clock", "realtime",
        "--seed", "3", "--clock", "realtime", "--rate", "2.5", "--wait-for", "recorder",
        "--wait-for", "launcher", "--mode", "router", "--listen", "tcp/127.0.0.1:2222",
    ],
    **{
        robot: [
            "agent", robot, "paper_static", "--run-id", "r1", "--connect", "tcp/127.0.0.1:2222",
            "--faults", "/abs/plan.toml", "--fault-seed", "3", "--fault-clock", "realtime",
            "--connect-timeout-s", "60",
        ]
        for robot in ("watcher", "pusher_l", "pusher_r")
    },
}  # fmt: skip
PLAIN_CHILDREN = {
    "sim": [
        "sim", "paper_static", "--run-id", "r1", "--connect", "tcp/127.0.0.1:1111",
        "--seed", "0", "--clock", "lockstep", "--rate", "1.0", "--wait-for", "launcher",
        "--mode", "router", "--listen", "tcp/127.0.0.1:2222",
    ],
    **{
        robot: [
            "agent", robot, "paper_static", "--run-id", "r1", "--connect", "tcp/127.0.0.1:2222",
            "--connect-timeout-s", "60",
        ]
        for robot in ("watcher", "pusher_l", "pusher_r")
    },
}  # fmt: skip


def test_the_children_receive_what_they_always_did() -> None:
    spec = parsed(
        ["run", "paper_static", "--seed", "3", "--clock", "realtime", "--rate", "2.5",
         "--faults", "/abs/plan.toml", "--record", "runs/x.mcap"]
    )  # fmt: skip
    faulted = Launch(spec, "r1", "tcp/127.0.0.1:1111", Path("runs/x.mcap"), ROBOTS)
    cmds = child_commands(faulted, "tcp/127.0.0.1:2222")
    assert cmds == FAULTED_CHILDREN
    assert list(cmds) == ["recorder", "sim", "watcher", "pusher_l", "pusher_r"]  # start order
    plain = Launch(parsed(["run", "paper_static"]), "r1", "tcp/127.0.0.1:1111", None, ROBOTS)
    cmds = child_commands(plain, "tcp/127.0.0.1:2222")
    assert cmds == PLAIN_CHILDREN and list(cmds) == ["sim", "watcher", "pusher_l", "pusher_r"]


def test_an_integer_rate_reaches_the_simulator_as_the_cli_would_write_it() -> None:
    launch = Launch(RunSpec(scenario="wall", rate=2), "r1", "tcp/127.0.0.1:1", None, ROBOTS)
    sim = child_commands(launch, "tcp/127.0.0.1:2")["sim"]
    assert sim[sim.index("--rate") + 1] == "2.0"
