"""The command line behaves as pipelines expect: JSON alone on stdout, whole lines to a pipe,
a version, and the shipped scenarios and fault plans listed with what each is."""

from __future__ import annotations

import json
from importlib.metadata import version
from pathlib import Path

from bus_schemas.scenario import builtin_names as scenario_names
from bus_schemas.scenario import load as load_scenario
from pushwatch.faults.plan import builtin_names as plan_names
from pushwatch.faults.plan import load as load_plan
from tests.conftest import free_port
from tests.integration.runs import pushwatch, run, spec_for


def test_version_is_the_installed_distributions() -> None:
    result = pushwatch("--version", timeout_s=60)
    assert result.returncode == 0
    assert result.stdout.strip() == f"pushwatch {version('pushwatch')}"


def test_plans_lists_every_shipped_plan_with_its_description() -> None:
    result = pushwatch("plans", timeout_s=60)
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == plan_names()
    for name, line in zip(plan_names(), lines, strict=True):
        assert line.endswith(load_plan(name).description)


def test_scenarios_lists_every_shipped_scenario_with_its_description() -> None:
    result = pushwatch("scenarios", timeout_s=60)
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == scenario_names()
    for name, line in zip(scenario_names(), lines, strict=True):
        assert line.endswith(load_scenario(name).description)


def test_run_json_prints_json_alone_on_stdout(run_id: str, tmp_path: Path) -> None:
    spec = spec_for("paper_static", run_id, f"tcp/127.0.0.1:{free_port()}", placement="composed")
    result = run(spec)
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout)  # the whole of stdout is one JSON document
    assert report["success"] is True
    assert "DELIVERED: box delivered" in result.stderr  # the person's summary went to stderr


def test_a_piped_table_keeps_long_names_whole(run_id: str, tmp_path: Path) -> None:
    long_id = run_id + "-" + "x" * 60  # a title far wider than rich's 80-column default
    path = tmp_path / "run.mcap"
    spec = spec_for(
        "paper_static", long_id, f"tcp/127.0.0.1:{free_port()}", placement="composed",
        recording_path=str(path),
    )  # fmt: skip
    assert run(spec).returncode == 0
    result = pushwatch("info", str(path), timeout_s=60)
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    assert any("/agent/pusher_l/cmd" in line for line in lines)
    assert any(long_id in line for line in lines)  # the run id whole, once, in the title


def _modules_loaded_by(code: str) -> set[str]:
    import subprocess
    import sys

    probe = f"import sys\n{code}\nprint('\\n'.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(done.stdout.split())


def test_a_node_process_loads_its_own_command_not_every_commands() -> None:
    """`pushwatch agent ...` (each robot's process) parses its command line without the
    recorder's MCAP, the hunt, the analysis, the launcher or the version's metadata lookup."""
    loaded = _modules_loaded_by("from pushwatch import cli\ncli.build_parser('agent')")
    heavy = ("mcap", "pushwatch.nodes.recorder", "pushwatch.hunt", "pushwatch.analysis",
             "pushwatch.launch", "importlib.metadata", "matplotlib")  # fmt: skip
    assert {m for m in loaded if m.startswith(heavy)} == set()
    assert "pushwatch.nodes.agent_shell" in loaded


def test_every_command_is_still_offered_when_none_is_named() -> None:
    from pushwatch import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sorted(sub.choices or ()) == sorted(cli._COMMANDS)
    assert cli._command_named(["--version"]) is None
    assert cli._command_named(["agent", "pusher_l"]) == "agent"
    assert cli._command_named(["nonsense"]) is None
