"""A role taken over, from a recording: when the robot was lost, when its role was awarded,
when the new holder was at work, when the team re-formed, and how well it pushed after.

From the bus as recorded (nobody's word but the messages'):

* the loss: the simulator's ``fault_kill`` (else ``process_lost``) of the robot;
* the new holder: the robot whose renewals say it holds the role at the end (after a
  partition two may have been awarded it); the award: the first ``role_awarded`` after the
  loss that names it; taken: its ``role_taken``;
* at work: the new pusher's ``docked``, or the new watcher's ``watcher_ready``;
* re-formed: the remaining pusher's ``formation_reformed`` (a pusher role), or the watcher's
  ready tick (the pushers go on from its first perception with a destination);
* the deviation after re-forming: |d − d0| of the box to the centroid of the robots that
  renew pusher_1 … pusher_k at the re-forming (k = 2: their midpoint), d0 the distance at
  tick 0 (of the pushers of the start), over every ground-truth tick from the re-forming on.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from bus_schemas import codec
from bus_schemas import messages as m

Recorded = Iterable[tuple[str, bytes]]  # (key relative to the run's prefix, payload)


@dataclass(frozen=True, slots=True)
class Takeover:
    lost: str
    role: str
    holder: str | None  # the robot that took the role over (None: nobody)
    control_hz: int
    loss_tick: int | None
    award_tick: int | None
    taken_tick: int | None
    at_work_tick: int | None  # docked (a pusher) or at its station (a watcher)
    reformed_tick: int | None
    mean_deviation_after_m: float | None
    max_deviation_after_m: float | None

    def seconds(self, since: int | None, until: int | None) -> float | None:
        if since is None or until is None:
            return None
        return (until - since) / self.control_hz


def _events(recorded: list[tuple[str, bytes]]) -> list[tuple[str, m.Event]]:
    return [
        (key, codec.decode(m.Event, payload))
        for key, payload in recorded
        if key.startswith(("events/", "faults/"))
    ]


def takeover(
    recorded: Recorded, lost: str, role: str, control_hz: int, pushers: tuple[str, ...]
) -> Takeover:
    """The takeover of ``role`` after robot ``lost`` was lost, in a run's messages;
    ``pushers``: the holders of pusher_1 … pusher_k at the start (the recording's
    formation, analysis.timeline.recording_pushers; k = 2: the pair)."""
    messages = list(recorded)
    events = _events(messages)

    def first(
        kind: str, where: str | None = None, detail: str = "", after: int = -1
    ) -> m.Event | None:
        return next(
            (
                e
                for key, e in events
                if e.kind == kind
                and (where is None or key == where)
                and e.detail.startswith(detail)
                and e.header.tick > after
            ),
            None,
        )

    loss = first("fault_kill", "faults/sim") or first("process_lost", "events/sim", lost)
    since = -1 if loss is None else loss.header.tick
    # The holder that stands at the end (after a partition two may have been awarded it), and
    # the award it holds the role by.
    holders = _holders(messages)
    final = [robot for tick, robot in holders.get(role, []) if tick > since]
    holder = final[-1] if final else None
    awarded = next(
        (
            e
            for _, e in events
            if e.kind == "role_awarded"
            and f"{role} to {holder}" in e.detail
            and e.header.tick > since
        ),
        None,
    )
    if awarded is not None:
        since = awarded.header.tick
    taken = None if holder is None else first("role_taken", f"events/{holder}", role, since)
    at_work: m.Event | None = None
    reformed: m.Event | None = None
    if holder is not None and role.startswith("pusher_"):
        at_work = first("docked", f"events/{holder}", after=since)
        reformed = next(
            (
                e
                for k, e in events
                if e.kind == "formation_reformed"
                and k != f"events/{holder}"
                and e.header.tick > since
            ),
            None,
        )
    elif holder is not None:
        at_work = reformed = first("watcher_ready", f"events/{holder}", after=since)
    after = tuple(_holder_at(holders, f"pusher_{i}", reformed) for i in range(1, len(pushers) + 1))
    mean, peak = _deviation_after(messages, reformed, pushers, after)
    return Takeover(
        lost=lost,
        role=role,
        holder=holder,
        control_hz=control_hz,
        loss_tick=None if loss is None else loss.header.tick,
        award_tick=None if awarded is None else awarded.header.tick,
        taken_tick=None if taken is None else taken.header.tick,
        at_work_tick=None if at_work is None else at_work.header.tick,
        reformed_tick=None if reformed is None else reformed.header.tick,
        mean_deviation_after_m=mean,
        max_deviation_after_m=peak,
    )


def _holders(messages: list[tuple[str, bytes]]) -> dict[str, list[tuple[int, str]]]:
    """role → (tick, robot) of every renewal that says it acted in the role, in tick order."""
    said: dict[str, list[tuple[int, str]]] = {}
    for key, payload in messages:
        if key.endswith("/role/renewal"):
            renewal = codec.decode(m.RoleRenewal, payload)
            said.setdefault(renewal.role, []).append((renewal.header.tick, renewal.robot))
    return {role: sorted(ticks) for role, ticks in said.items()}


def _holder_at(
    holders: dict[str, list[tuple[int, str]]], role: str, event: m.Event | None
) -> str | None:
    """The robot that said it acted in ``role`` at the event's tick (the last of them)."""
    if event is None:
        return None
    at = [robot for tick, robot in holders.get(role, []) if tick == event.header.tick]
    return at[-1] if at else None


def _deviation_after(
    messages: list[tuple[str, bytes]],
    reformed: m.Event | None,
    pushers: tuple[str, ...],
    after: tuple[str | None, ...],
) -> tuple[float | None, float | None]:
    """|d − d0| from the re-forming on, of the pushers then (d0: of those at the start)."""
    truths = [codec.decode(m.GroundTruth, p) for key, p in messages if key == "truth/state"]
    now = [robot for robot in after if robot is not None]
    if reformed is None or not truths or len(now) != len(after):
        return None, None
    d0 = _distance(truths[0], list(pushers))
    samples = [abs(_distance(t, now) - d0) for t in truths if t.header.tick >= reformed.header.tick]
    if not samples:
        return None, None
    return sum(samples) / len(samples), max(samples)


def _distance(truth: m.GroundTruth, pushers: list[str]) -> float:
    """The box's distance to the pushers' centroid (two: their midpoint, summed as before)."""
    poses = {r.name: r.pose for r in truth.robots}
    first, *rest = (poses[p] for p in pushers)
    mid_x = sum((p.x_m for p in rest), first.x_m) / len(pushers)
    mid_y = sum((p.y_m for p in rest), first.y_m) / len(pushers)
    return math.hypot(truth.box.x_m - mid_x, truth.box.y_m - mid_y)
