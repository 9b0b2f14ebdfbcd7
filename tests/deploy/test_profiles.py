"""The files in deploy/: consistent with each other, with the CLI, and free of real secrets."""

from __future__ import annotations

import re
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from bus_schemas.keys import ROBOTS
from pushwatch.bus.security import PROCESSES, install_secured_profile, main
from pushwatch.cli import build_parser
from tests.deploy.procs import DEPLOY

SYSTEMD = DEPLOY / "systemd"


def _acl(path: Path) -> str:
    text = path.read_text()
    return text[text.index("  access_control: {") :]


def test_the_mtls_router_has_the_secured_routers_rules_and_policies() -> None:
    secured = _acl(DEPLOY / "router-secured.json5")
    mtls = _acl(DEPLOY / "mtls" / "router.json5")
    assert mtls == secured.replace("usernames:", "cert_common_names:")


@pytest.mark.parametrize("process", PROCESSES)
def test_every_process_has_an_identity_in_every_profile(process: str) -> None:
    for router in (DEPLOY / "router-secured.json5", DEPLOY / "mtls" / "router.json5"):
        assert re.search(rf'{{ id: "{process}", \w+: \["{process}"\] }}', router.read_text())
    users = (DEPLOY / "users.txt").read_text().splitlines()
    assert f"{process}:CHANGE-ME-{process}" in users
    for hosts in (DEPLOY / "hosts", DEPLOY / "mtls" / "hosts"):
        text = (hosts / f"{process}.json5").read_text()
        assert 'mode: "client"' in text and "multicast: { enabled: false }" in text
    assert (
        f'user: "{process}", password: "CHANGE-ME-{process}"'
        in (DEPLOY / "hosts" / f"{process}.json5").read_text()
    )
    assert f'"certs/{process}.pem"' in (DEPLOY / "mtls" / "hosts" / f"{process}.json5").read_text()


def test_the_templates_hold_no_real_password() -> None:
    for path in [*DEPLOY.glob("*.json5"), *DEPLOY.glob("**/hosts/*.json5"), DEPLOY / "users.txt"]:
        for password in re.findall(r'password: "([^"]*)"', path.read_text()):
            assert password.startswith("CHANGE-ME-"), path
    for line in (DEPLOY / "users.txt").read_text().splitlines():
        assert line.split(":", 1)[1].startswith("CHANGE-ME-")


def test_an_installed_profile_has_fresh_private_passwords(tmp_path: Path) -> None:
    one = install_secured_profile(DEPLOY, tmp_path / "one")
    two = install_secured_profile(DEPLOY, tmp_path / "two")
    assert set(one.passwords) == {"router", *PROCESSES}
    assert not set(one.passwords.values()) & set(two.passwords.values())
    assert all(len(pw) >= 20 and ":" not in pw for pw in one.passwords.values())
    written = [one.router_config, one.folder / "users.txt", *(one.folder / "hosts").iterdir()]
    for path in written:
        assert not re.search(r"CHANGE-ME-\w", path.read_text()), path
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    users = dict(line.split(":", 1) for line in (one.folder / "users.txt").read_text().split())
    for process in PROCESSES:
        assert f'password: "{users[process]}"' in one.client_config(process).read_text()
    assert f'dictionary_file: "{one.folder}/users.txt"' in one.router_config.read_text()


def test_the_install_command_reports_a_missing_template_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["credentials", "--deploy", str(tmp_path / "nowhere"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pushwatch security:") and "\n" not in err
    assert main(["credentials", "--deploy", str(DEPLOY), "--out", str(tmp_path / "etc")]) == 0


# ---- systemd units


def _environment() -> dict[str, str]:
    env = {}
    for line in (SYSTEMD / "pushwatch.env").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, value = line.split("=", 1)
            env[name] = value
    return env


def _exec_start(unit: Path) -> str:
    lines = [ln for ln in unit.read_text().splitlines() if ln.startswith("ExecStart=")]
    assert len(lines) == 1, unit
    return lines[0].removeprefix("ExecStart=")


UNITS = {
    "pushwatch-router.service": [""],
    "pushwatch-agent@.service": list(ROBOTS),
    "pushwatch-sim.service": [""],
    "pushwatch-recorder.service": [""],
}


def test_every_unit_is_shipped() -> None:
    assert {p.name for p in SYSTEMD.glob("*.service")} == set(UNITS)


@pytest.mark.parametrize(
    ("unit", "instance"), [(u, i) for u, instances in UNITS.items() for i in instances]
)
def test_a_units_command_line_is_one_the_cli_accepts(unit: str, instance: str) -> None:
    env = _environment()
    line = _exec_start(SYSTEMD / unit).replace("%i", instance)
    line = re.sub(r"\$\{(\w+)\}", lambda mt: env[mt.group(1)], line)
    program, *argv = shlex.split(line)
    assert program == "/opt/pushwatch/venv/bin/pushwatch"
    args = build_parser().parse_args(argv)
    if args.command == "router":
        assert args.zenoh_config == "/etc/pushwatch/router-secured.json5"
        return
    assert args.run_id == env["PUSHWATCH_RUN_ID"]
    assert args.connect == [env["PUSHWATCH_ROUTER"]] and args.mode == "client"
    name = instance or {"sim": "sim", "record": "recorder"}[args.command]
    assert args.zenoh_config == f"/etc/pushwatch/hosts/{name}.json5"


def _settings(unit: Path) -> dict[str, str]:
    found = {}
    for line in unit.read_text().splitlines():
        if "=" in line and not line.startswith(("#", "ExecStart")):
            name, value = line.split("=", 1)
            found[name] = value
    return found


def test_an_agent_unit_restarts_as_pushwatch_run_does() -> None:
    """The same semantics as `pushwatch run --restart on-failure` (launch/restart_policy.py):
    a failure restarts it soon, at most LIMITS.burst times in LIMITS.interval_s (systemd counts
    starts: the first one and the restarts), exit 2 is not restarted; and it waits for a router
    that is not up yet by itself, since the start limit no longer retries for ever."""
    from pushwatch.launch.restart_policy import BAD_INPUT, LIMITS

    agent = _settings(SYSTEMD / "pushwatch-agent@.service")
    assert agent["Restart"] == "on-failure"
    assert agent["StartLimitBurst"] == str(LIMITS.burst + 1)
    assert agent["StartLimitIntervalSec"] == f"{LIMITS.interval_s:g}"
    assert agent["RestartPreventExitStatus"] == str(BAD_INPUT)
    restart_s = float(agent["RestartSec"].removesuffix("s"))
    assert 0 < restart_s <= 2  # well inside the lockstep deadline (10 s) with the start-up
    argv = shlex.split(_exec_start(SYSTEMD / "pushwatch-agent@.service"))
    assert "--first-tick" not in argv  # it joins the newest tick it sees
    assert float(argv[argv.index("--connect-timeout-s") + 1]) >= 600
    for unit in ("pushwatch-sim.service", "pushwatch-recorder.service"):  # they cannot rejoin
        assert _settings(SYSTEMD / unit)["Restart"] == "no", unit


def test_systemd_accepts_the_units(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed")
    pushwatch = Path(sys.executable).parent / "pushwatch"
    if not pushwatch.exists():
        pytest.skip(f"no pushwatch script beside {sys.executable}")
    for unit in SYSTEMD.glob("*.service"):
        text = unit.read_text().replace("/opt/pushwatch/venv/bin/pushwatch", str(pushwatch))
        name = unit.name.replace("@.service", "@watcher.service")
        (tmp_path / name).write_text(text)
    done = subprocess.run(
        [analyze, "verify", "--man=no", *sorted(str(p) for p in tmp_path.iterdir())],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    about_units = [ln for ln in done.stderr.splitlines() if ".service" in ln]
    assert about_units == [], done.stderr
    if done.returncode != 0:  # systemd-analyze could not run here at all
        pytest.skip(f"systemd-analyze verify failed: {done.stderr.strip()[:200]}")


def test_every_client_config_retries_a_lost_link_as_pushwatch_does() -> None:
    """Issue 11: each shipped client config paces Zenoh's reconnection like the configs
    pushwatch builds itself (RECONNECT_RETRY), so a blip heals as fast on every host."""
    import json

    from pushwatch.bus.zenoh_bus import RECONNECT_RETRY, BusConfig, _zenoh_config

    configs = [DEPLOY / "client.json5", *DEPLOY.glob("hosts/*.json5")]
    configs += DEPLOY.glob("mtls/hosts/*.json5")
    for path in configs:
        conf = _zenoh_config(BusConfig(config_file=str(path)))
        retry = json.loads(conf.get_json("connect/retry"))
        assert retry == {
            k: float(v) if k.endswith("factor") else v for k, v in RECONNECT_RETRY.items()
        }, path


def test_every_shipped_config_turns_zenohs_shared_memory_off_as_pushwatch_does() -> None:
    """Zenoh's default shared-memory pool costs every process on a host +17 MB for messages a
    copy moves for nothing (README, Memory); a shipped config must not bring it back."""
    import json

    from pushwatch.bus.zenoh_bus import SHARED_MEMORY, BusConfig, _zenoh_config

    configs = [p for p in DEPLOY.rglob("*.json5") if "mode:" in p.read_text()]
    assert len(configs) >= 10
    for path in configs:
        router = "router" in path.name
        conf = _zenoh_config(
            BusConfig(config_file=str(path), mode="router" if router else "client")
        )
        assert json.loads(conf.get_json("transport/shared_memory/enabled")) is SHARED_MEMORY, path
