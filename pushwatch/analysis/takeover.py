"""A role taken over, from a recording: when the robot was lost, when its role was awarded,
when the new holder was at work, when the team re-formed, and how well it pushed after.

From the bus as recorded (nobody's word but the messages'): the loss is the simulator's
``fault_kill`` (or ``process_lost``) of the robot; the award and the taking are the role
events (``role_awarded``, ``role_taken``); at work is the new pusher's ``docked`` or the new
watcher's ``watcher_ready``; re-formed is the remaining pusher's ``formation_reformed`` (a
pusher role) or the watcher's ready tick (the watcher's role: the pushers go on from its first
perception with a destination). The deviation after re-forming is |d − d0| of the box to the
midpoint of the robots that hold pusher_1 and pusher_2 then, d0 the distance at tick 0 (of the
pushers of the start), over every ground-truth tick from the re-forming on.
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
    recorded: Recorded, lost: str, role: str, control_hz: int, pushers: tuple[str, str]
) -> Takeover:
    """The takeover of ``role`` after robot ``lost`` was lost, in a run's messages;
    ``pushers``: the holders of pusher_1 and pusher_2 at the start (the recording's
    formation, analysis.timeline.recording_pushers)."""
    messages = list(recorded)
    events = _events(messages)

    def first(kind: str, where: str | None = None, detail: str = "") -> m.Event | None:
        return next(
            (
                e
                for key, e in events
                if e.kind == kind
                and (where is None or key == where)
                and e.detail.startswith(detail)
            ),
            None,
        )

    loss = first("fault_kill", "faults/sim") or first("process_lost", "events/sim", lost)
    awarded = next(
        (e for _, e in events if e.kind == "role_awarded" and f"{role} to " in e.detail),
        None,
    )
    holder = None
    if awarded is not None:
        holder = awarded.detail.split(f"{role} to ", 1)[1].split(",")[0].strip()
    taken = None if holder is None else first("role_taken", f"events/{holder}", role)
    at_work: m.Event | None = None
    reformed: m.Event | None = None
    if holder is not None and role.startswith("pusher_"):
        at_work = first("docked", f"events/{holder}")
        reformed = next(
            (
                e
                for key, e in events
                if e.kind == "formation_reformed" and key != f"events/{holder}"
            ),
            None,
        )
    elif holder is not None:
        at_work = reformed = first("watcher_ready", f"events/{holder}")
    mean, peak = _deviation_after(messages, reformed, pushers, lost, holder)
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


def _deviation_after(
    messages: list[tuple[str, bytes]],
    reformed: m.Event | None,
    pushers: tuple[str, str],
    lost: str,
    holder: str | None,
) -> tuple[float | None, float | None]:
    truths = [codec.decode(m.GroundTruth, p) for key, p in messages if key == "truth/state"]
    if reformed is None or not truths:
        return None, None
    d0 = _distance(truths[0], list(pushers))
    after = [p if p != lost else (holder or p) for p in pushers]
    samples = [
        abs(_distance(t, after) - d0) for t in truths if t.header.tick >= reformed.header.tick
    ]
    if not samples:
        return None, None
    return sum(samples) / len(samples), max(samples)


def _distance(truth: m.GroundTruth, pushers: list[str]) -> float:
    poses = {r.name: r.pose for r in truth.robots}
    a, b = poses[pushers[0]], poses[pushers[1]]
    mid_x, mid_y = (a.x_m + b.x_m) / 2.0, (a.y_m + b.y_m) / 2.0
    return math.hypot(truth.box.x_m - mid_x, truth.box.y_m - mid_y)
