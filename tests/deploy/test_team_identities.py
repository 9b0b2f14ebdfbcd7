"""Secured profiles for any team (issue 14): every robot of a scenario's ``[[robots]]`` — spares,
any id — gets its own identity (password or certificate), client config and ACL entries, made
from the templates (pushwatch/bus/team_acl.py); the shipped entries are those made for the
table form's three robots."""

from __future__ import annotations

import asyncio
import random
import re
from contextlib import ExitStack
from pathlib import Path

import pytest

from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from pushwatch.bus.security import (
    LEGACY_MEMBERS,
    SERVICES,
    ProfileError,
    common_name,
    install_mtls_profile,
    install_secured_profile,
    main,
    scenario_members,
)
from pushwatch.bus.team_acl import Member, marked_sections, robot_entries, with_team
from pushwatch.bus.zenoh_bus import BusConfig, BusError, open_bus, open_router
from tests.conftest import free_port
from tests.deploy.acl_helpers import Inbox, message, publish_until_seen
from tests.deploy.procs import DEPLOY, Processes, assert_delivered, recorded_summary, start_team

ROUTERS = ((DEPLOY / "router-secured.json5", "usernames"),
           (DEPLOY / "mtls" / "router.json5", "cert_common_names"))  # fmt: skip
ODD_TEAM = (
    Member("scout", frozenset({"watch"})),
    Member("left_bot", frozenset({"push"})),
    Member("right_bot", frozenset({"push"})),
    Member("reserve", frozenset({"watch", "push"})),
)


@pytest.mark.parametrize(("router", "field"), ROUTERS, ids=["secured", "mtls"])
def test_the_shipped_robot_entries_are_those_made_for_the_table_form(
    router: Path, field: str
) -> None:
    assert marked_sections(router.read_text()) == robot_entries(LEGACY_MEMBERS, field)
    assert with_team(router.read_text(), LEGACY_MEMBERS, field) == router.read_text()


@pytest.mark.parametrize("hosts", [DEPLOY / "hosts", DEPLOY / "mtls" / "hosts"], ids=str)
def test_the_robot_client_template_makes_the_shipped_robot_configs(hosts: Path) -> None:
    template = (hosts / "robot.json5.in").read_text()
    for robot in LEGACY_MEMBERS:
        assert template.replace("@ROBOT@", robot.id) == (hosts / f"{robot.id}.json5").read_text()


def _rule_keys(text: str, rule: str) -> list[str]:
    found = re.search(rf'{{ id: "{rule}",.*?key_exprs: \[(.*?)\] }}', text, re.S)
    assert found is not None, rule
    return re.findall(r'"([^"]+)"', found.group(1))


def test_every_robot_of_any_team_gets_its_own_identity_and_rules(tmp_path: Path) -> None:
    profile = install_secured_profile(DEPLOY, tmp_path / "etc", team=ODD_TEAM)
    ids = [r.id for r in ODD_TEAM]
    assert set(profile.passwords) == {"router", *SERVICES, *ids}
    router = profile.router_config.read_text()
    assert not re.search(r"CHANGE-ME-\w", router)
    for robot in ids:
        assert re.search(rf'{{ id: "{robot}", usernames: \["{robot}"\] }}', router)
        assert re.search(rf'{{ id: "{robot}", subjects: \["{robot}"\],', router)
        client = profile.client_config(robot).read_text()
        assert f'user: "{robot}", password: "{profile.passwords[robot]}"' in client
    assert not re.search(r'"(watcher|pusher_l|pusher_r)', router)  # none of the table form's
    assert not (profile.folder / "hosts" / "watcher.json5").exists()
    # Own keys only; a watcher may publish a perception, a pusher may not.
    assert "pushwatch/*/agent/scout/perception" in _rule_keys(router, "scout_publish")
    assert "pushwatch/*/agent/reserve/perception" in _rule_keys(router, "reserve_publish")
    published = _rule_keys(router, "left_bot_publish")
    assert all("/left_bot/" in k or k.endswith("/left_bot") for k in published), published
    assert not any(k.endswith("/perception") for k in published)
    # It reads what its process subscribes to: its sensors, the others' states and perceptions.
    reads = _rule_keys(router, "left_bot_subscribe")
    assert reads == [
        "pushwatch/*/sim/left_bot/*", "pushwatch/*/agent/scout/state",
        "pushwatch/*/agent/right_bot/state", "pushwatch/*/agent/reserve/state",
        "pushwatch/*/agent/scout/perception", "pushwatch/*/agent/reserve/perception",
    ]  # fmt: skip
    assert _rule_keys(router, "left_bot_receive") == reads
    assert not any("truth" in k for k in reads)


def test_an_mtls_profile_has_a_certificate_per_robot_of_the_team(tmp_path: Path) -> None:
    pytest.importorskip("cryptography")
    team = scenario_members("paper_static_two_spares")
    profile = install_mtls_profile(DEPLOY, tmp_path / "etc", team=team)
    certs = profile.folder / "certs"
    for robot in (r.id for r in team):
        assert common_name(certs / f"{robot}.pem") == robot
        assert f'"{certs}/{robot}.pem"' in profile.client_config(robot).read_text()
        router = profile.router_config.read_text()
        assert f'{{ id: "{robot}", cert_common_names: ["{robot}"] }}' in router


def test_the_install_command_takes_a_scenario_and_refuses_a_bad_one_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "etc"
    args = ["credentials", "--deploy", str(DEPLOY), "--out", str(out)]
    assert main([*args, "--scenario", "paper_static_spare"]) == 0
    assert "spare_1:" in (out / "users.txt").read_text()
    assert (out / "hosts" / "spare_1.json5").is_file()
    capsys.readouterr()
    assert main([*args, "--scenario", "no_such_scenario"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pushwatch security:") and "\n" not in err
    with pytest.raises(ProfileError, match="service"):
        install_secured_profile(DEPLOY, tmp_path / "x", team=(Member("viewer", frozenset()),))


def test_a_spares_identity_publishes_its_own_keys_and_cannot_forge_a_pushers(
    tmp_path: Path, run_id: str
) -> None:
    """Over the real router: spare_1 (paper_static_spare's) is refused by the table form's
    profile, and admitted by its team's, where its renewal reaches the team and a command it
    forges for pusher_l reaches nobody."""
    keys = RunKeys(run_id)
    rng = random.Random("spare")
    own = [message(keys.role_renewal("spare_1"), m.RoleRenewal, rng)]
    forged = [message(keys.command("pusher_l"), m.WheelCommand, rng) for _ in range(3)]
    legacy = install_secured_profile(DEPLOY, tmp_path / "legacy")
    (tmp_path / "spare.json5").write_text(
        '{ mode: "client", transport: { auth: { usrpwd: { user: "spare_1", password: "x" } } } }'
    )
    team = install_secured_profile(
        DEPLOY, tmp_path / "team", team=scenario_members("paper_static_spare")
    )

    async def refused() -> None:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        with open_router([endpoint], config_file=str(legacy.router_config)):
            cfg = BusConfig(connect=(endpoint,), config_file=str(tmp_path / "spare.json5"))
            with open_bus(cfg, asyncio.get_running_loop()):
                pass

    with pytest.raises(BusError, match="cannot open Zenoh session"):
        asyncio.run(refused())
    pusher, sim = Inbox(), Inbox()

    async def admitted() -> None:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        loop = asyncio.get_running_loop()
        with ExitStack() as stack:
            stack.enter_context(open_router([endpoint], config_file=str(team.router_config)))

            def bus(identity: str):  # type: ignore[no-untyped-def]
                cfg = BusConfig(connect=(endpoint,), config_file=str(team.client_config(identity)))
                return stack.enter_context(open_bus(cfg, loop))

            bus("pusher_l").subscribe(keys.role_renewal("spare_1"), pusher)
            bus("sim").subscribe(keys.command("pusher_l"), sim)
            spare = bus("spare_1")
            for key, payload in forged:
                spare.put(key, payload)
            await publish_until_seen(spare, own, pusher, "spare_1's renewal")
            await asyncio.sleep(0.3)

    asyncio.run(admitted())
    assert sim.payloads() & {p for _, p in forged} == set()


def test_the_secured_profile_of_a_team_with_a_spare_completes_its_run(
    procs: Processes, run_id: str, tmp_path: Path
) -> None:
    """Every process of paper_static_spare on its own, through the router of its team's secured
    profile: the spare's token, renewals and states must pass (every robot waits for its renewal
    each tick), and the box is delivered. The table form's profile has no identity for it."""
    team = scenario_members("paper_static_spare")
    profile = install_secured_profile(DEPLOY, tmp_path / "etc", team=team)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    recording = tmp_path / "run.mcap"
    robots = tuple(r.id for r in team)
    configs = {name: profile.client_config(name) for name in ("recorder", "sim", *robots)}
    with open_router([endpoint], config_file=str(profile.router_config)):
        started = start_team(
            procs, run_id, endpoint, recording, configs=configs,
            scenario="paper_static_spare", robots=robots,
        )  # fmt: skip
        codes = procs.wait(list(started.values()))
    assert codes == dict.fromkeys(started, 0), procs.report()
    assert_delivered(recorded_summary(recording, run_id))
