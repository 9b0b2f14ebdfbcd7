"""The receive-side fault decision: what happens to one arriving message.

One :class:`FaultEngine` per receiving process. A decision depends only on (plan, seed,
receiver, key, sender, seq, tick, and the message's own sim time for rule windows) — never on
when or in which order messages arrive — so a lockstep run with the same seed and plan injects
exactly the same faults every time. Deciding on the receiving side is what lets a lockstep run
lose or hold a message without losing its step (DESIGN.md, Faults).

Several rules may match one message; they compose like chained netem stages: any drop wins
(the first in file order is reported), else the delays add up, each duplicate adds a copy, and
a reorder holds the message until the next one of its key.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

from bus_schemas.keys import matches
from pushwatch.faults.draws import Draws, GilbertElliottChain
from pushwatch.faults.plan import PROCESSES, RECORDER, Delay, FaultPlan, GilbertElliott, Rule

FaultKind = Literal["drop", "delay", "duplicate", "reorder", "partition", "frozen"]


class Action(StrEnum):
    DELIVER = "deliver"
    DROP = "drop"
    HOLD = "hold"
    DUPLICATE = "duplicate"
    REORDER = "reorder"


@dataclass(frozen=True, slots=True)
class Fault:
    """One injected fault, to be published as an Event (kind ``fault_<kind>``)."""

    rule: str
    kind: FaultKind
    detail: str

    @property
    def event_kind(self) -> str:
        return f"fault_{self.kind}"


@dataclass(frozen=True, slots=True)
class Decision:
    """What to do with a message. ``action`` summarises; the other fields are what to do.

    A held message may also be duplicated or reordered: ``action`` then says HOLD, and
    ``copies``/``reorder`` still apply when it is released.
    """

    action: Action
    faults: tuple[Fault, ...] = ()
    release_tick: int | None = None  # lockstep HOLD: due when the receiver reaches this tick
    delay_s: float = 0.0  # realtime HOLD: due this long after arrival
    copies: int = 1
    reorder: bool = False
    reorder_max_ticks: int = 0  # a reordered message waits at most until tick + this

    @property
    def rule(self) -> str | None:
        return self.faults[0].rule if self.faults else None

    @property
    def detail(self) -> str:
        return "; ".join(f.detail for f in self.faults)


DELIVER = Decision(Action.DELIVER)


@dataclass(frozen=True, slots=True)
class MessageId:
    """Everything a decision may depend on, taken from the message's header and key."""

    key: str
    sender: str
    seq: int
    tick: int
    sim_time_s: float

    def describe(self, receiver: str) -> str:
        return f"{self.key} seq {self.seq} tick {self.tick} {self.sender}->{receiver}"


@dataclass(frozen=True, slots=True)
class Effect:
    fault: Fault
    drop: bool = False
    delay_ticks: int = 0
    delay_s: float = 0.0
    duplicate: bool = False
    reorder_max_ticks: int = 0  # > 0: reorder


class CompiledRule:
    """A message rule as one receiver sees it: filters resolved, draws keyed to the link."""

    def __init__(self, rule: Rule, receiver: str, seed: int) -> None:
        self.rule = rule
        self.receiver = receiver
        self.start_s, self.end_s = rule.window
        self._senders = None if rule.senders is None else frozenset(rule.senders)
        # "sender" scope: every receiver makes the same draw, so all lose the same messages.
        self.link = "*" if rule.scope == "sender" else receiver
        self.seed = seed
        self.draws = Draws(seed, rule.name, self.link)

    def matches(self, key: str, sender: str) -> bool:
        if self._senders is not None and sender not in self._senders:
            return False
        return any(matches(expr, key) for expr in self.rule.key_exprs)

    def active_at(self, sim_time_s: float) -> bool:
        return self.start_s <= sim_time_s < self.end_s

    def uniform(self, purpose: str, msg: MessageId) -> float:
        return self.draws.uniform(purpose, msg.key, msg.sender, msg.seq, msg.tick)

    def fault(self, kind: FaultKind, what: str, msg: MessageId) -> Fault:
        return Fault(
            self.rule.name, kind, f"{self.rule.name}: {what}: {msg.describe(self.receiver)}"
        )

    def decide(self, msg: MessageId) -> Effect | None:
        raise NotImplementedError


class BernoulliDropRule(CompiledRule):
    def __init__(self, rule: Rule, receiver: str, seed: int, probability: float) -> None:
        super().__init__(rule, receiver, seed)
        self.probability = probability

    def decide(self, msg: MessageId) -> Effect | None:
        if not self.uniform("drop", msg) < self.probability:
            return None
        return Effect(self.fault("drop", f"dropped (p={self.probability:g})", msg), drop=True)


class BurstDropRule(CompiledRule):
    """Gilbert-Elliott loss: one chain per (key, sender) on this link, stepped per seq."""

    def __init__(self, rule: Rule, receiver: str, seed: int, params: GilbertElliott) -> None:
        super().__init__(rule, receiver, seed)
        self.params = params
        self._chains: dict[tuple[str, str], GilbertElliottChain] = {}

    def chain(self, key: str, sender: str) -> GilbertElliottChain:
        found = self._chains.get((key, sender))
        if found is None:
            draws = Draws(self.seed, self.rule.name, self.link, "chain", key, sender)
            found = self._chains[(key, sender)] = GilbertElliottChain(self.params, draws)
        return found

    def decide(self, msg: MessageId) -> Effect | None:
        chain = self.chain(msg.key, msg.sender)
        bad = chain.bad_at(msg.seq)
        if not self.uniform("ge-loss", msg) < chain.loss_probability(bad):
            return None
        state = "bad" if bad else "good"
        return Effect(
            self.fault("drop", f"dropped (Gilbert-Elliott, {state} state)", msg), drop=True
        )


class DelayRule(CompiledRule):
    def __init__(self, rule: Rule, receiver: str, seed: int, delay: Delay, control_hz: int) -> None:
        super().__init__(rule, receiver, seed)
        self.delay = delay
        self.control_hz = control_hz

    def amount(self, u: float) -> tuple[int, float]:
        """(ticks, seconds) of this message's delay; one draw jitters both alike."""
        d = self.delay
        ticks: int | None = None
        ms: float | None = None
        if d.ticks is not None:
            j = d.jitter_ticks or 0
            ticks = d.ticks + min(int(u * (2 * j + 1)), 2 * j) - j  # uniform in [-j, j]
        if d.ms is not None:
            ms = d.ms + (2.0 * u - 1.0) * (d.jitter_ms or 0.0)
        if ticks is None:
            assert ms is not None
            # A message late by part of a period is seen at the receiver's next tick.
            ticks = max(0, math.ceil(ms * self.control_hz / 1000.0 - 1e-9))
        if ms is None:
            ms = ticks * 1000.0 / self.control_hz
        return ticks, ms / 1000.0

    def decide(self, msg: MessageId) -> Effect | None:
        ticks, seconds = self.amount(self.uniform("delay", msg))
        if ticks == 0 and seconds <= 0.0:
            return None
        what = f"held {ticks} ticks (until tick {msg.tick + ticks}) / {seconds * 1000.0:g} ms"
        return Effect(self.fault("delay", what, msg), delay_ticks=ticks, delay_s=seconds)


class DuplicateRule(CompiledRule):
    def __init__(self, rule: Rule, receiver: str, seed: int, probability: float) -> None:
        super().__init__(rule, receiver, seed)
        self.probability = probability

    def decide(self, msg: MessageId) -> Effect | None:
        if not self.uniform("duplicate", msg) < self.probability:
            return None
        what = f"delivered twice (p={self.probability:g})"
        return Effect(self.fault("duplicate", what, msg), duplicate=True)


class ReorderRule(CompiledRule):
    def __init__(
        self, rule: Rule, receiver: str, seed: int, probability: float, max_ticks: int
    ) -> None:
        super().__init__(rule, receiver, seed)
        self.probability = probability
        self.max_ticks = max_ticks

    def decide(self, msg: MessageId) -> Effect | None:
        if not self.uniform("reorder", msg) < self.probability:
            return None
        what = f"held until after the next message of the key (p={self.probability:g})"
        return Effect(self.fault("reorder", what, msg), reorder_max_ticks=self.max_ticks)


class PartitionRule(CompiledRule):
    """A partition seen from one receiver: messages from the processes on the other side."""

    def __init__(self, rule: Rule, receiver: str, seed: int, cut_from: frozenset[str]) -> None:
        super().__init__(rule, receiver, seed)
        self.cut_from = cut_from
        assert rule.partition is not None
        self.label = rule.partition.process

    def matches(self, key: str, sender: str) -> bool:
        return sender in self.cut_from and super().matches(key, sender)

    def decide(self, msg: MessageId) -> Effect | None:
        what = f"dropped (partition: {self.label} cut off)"
        return Effect(self.fault("partition", what, msg), drop=True)


class FreezeRule(CompiledRule):
    """A frozen process seen from one receiver, over the freeze's window of message time.

    A SIGSTOPped process neither acts nor hears: whatever it sends stamped in the window (after
    SIGCONT it catches up on those ticks) is lost to the others, and whatever it receives
    stamped in the window is lost to it. So in lockstep the frozen ticks are settled for
    everyone at once, and the process resumes at the tick the freeze ends — the same run every
    time, however long the freeze took on the wall clock.
    """

    def __init__(self, rule: Rule, receiver: str, seed: int, cut_from: frozenset[str]) -> None:
        super().__init__(rule, receiver, seed)
        assert rule.freeze is not None
        self.process = rule.freeze.process
        self.start_s, self.end_s = freeze_window(rule)
        self.cut_from = cut_from

    def matches(self, key: str, sender: str) -> bool:
        return sender in self.cut_from

    def decide(self, msg: MessageId) -> Effect | None:
        return Effect(self.fault("frozen", f"lost ({self.process} frozen)", msg), drop=True)


def freeze_window(rule: Rule) -> tuple[float, float]:
    assert rule.freeze is not None
    return rule.freeze.at_s, rule.freeze.at_s + rule.freeze.for_s


def freeze_peers(rule: Rule, receiver: str, processes: Sequence[str]) -> frozenset[str]:
    """The senders whose messages ``receiver`` loses while ``rule``'s process is frozen
    (``processes``: the run's, the recorder included)."""
    assert rule.freeze is not None
    frozen = rule.freeze.process
    if receiver == RECORDER:
        return frozenset()  # the recording keeps what was really sent, stamps and all
    if receiver == frozen:
        return frozenset(p for p in processes if p not in (frozen, RECORDER))
    return frozenset({frozen})


def compile_rule(
    rule: Rule, receiver: str, seed: int, control_hz: int, processes: Sequence[str] = PROCESSES
) -> CompiledRule | None:
    """The rule as ``receiver`` applies it, or None when it can never touch this receiver
    (``processes``: the run's; PROCESSES: those of a table-form scenario)."""
    if rule.freeze is not None:
        cut = freeze_peers(rule, receiver, processes)
        return FreezeRule(rule, receiver, seed, cut) if cut else None
    if rule.kill is not None:
        return None  # liveliness tells everyone; no message is decided by it
    if rule.push is not None:
        return None  # the simulator's world applies it; no message is decided by it
    if rule.partition is not None:
        cut = partition_peers(rule, receiver, processes)
        return PartitionRule(rule, receiver, seed, cut) if cut else None
    if not rule.reaches(receiver):
        return None
    if rule.drop is not None:
        if rule.drop.gilbert_elliott is not None:
            return BurstDropRule(rule, receiver, seed, rule.drop.gilbert_elliott)
        assert rule.drop.probability is not None
        return BernoulliDropRule(rule, receiver, seed, rule.drop.probability)
    if rule.delay is not None:
        return DelayRule(rule, receiver, seed, rule.delay, control_hz)
    if rule.duplicate is not None:
        return DuplicateRule(rule, receiver, seed, rule.duplicate.probability)
    if rule.reorder is not None:
        r = rule.reorder
        return ReorderRule(rule, receiver, seed, r.probability, r.max_hold_ticks)
    return None


def partition_peers(rule: Rule, receiver: str, processes: Sequence[str]) -> frozenset[str]:
    """The senders whose messages ``receiver`` loses under this partition (both directions);
    unset ``others``: every one of ``processes`` but the partitioned one and the recorder."""
    p = rule.partition
    assert p is not None
    others = frozenset(
        p.others
        if p.others is not None
        else (q for q in processes if q not in (p.process, RECORDER))
    )
    if receiver == p.process:
        return others
    if receiver in others:
        return frozenset({p.process})
    return frozenset()


def combine(msg: MessageId, effects: list[Effect]) -> Decision:
    if not effects:
        return DELIVER
    drops = [e for e in effects if e.drop]
    if drops:
        return Decision(Action.DROP, faults=(drops[0].fault,))
    ticks = sum(e.delay_ticks for e in effects)
    seconds = sum(e.delay_s for e in effects)
    copies = 1 + sum(e.duplicate for e in effects)
    reorders = [e.reorder_max_ticks for e in effects if e.reorder_max_ticks > 0]
    if ticks > 0 or seconds > 0.0:
        action = Action.HOLD
    elif reorders:
        action = Action.REORDER
    else:
        action = Action.DUPLICATE
    return Decision(
        action,
        faults=tuple(e.fault for e in effects),
        release_tick=msg.tick + ticks if ticks > 0 else None,
        delay_s=seconds,
        copies=copies,
        reorder=bool(reorders),
        reorder_max_ticks=min(reorders, default=0),
    )


class FaultEngine:
    """Decides, for one receiving process, the fate of every message it receives.

    ``seed`` is the run's seed (the plan's ``seed_offset`` is added); ``control_hz`` converts
    delays given in ms to ticks and back. Holds no clock and no RNG: only caches.
    """

    def __init__(
        self,
        plan: FaultPlan,
        seed: int,
        receiver: str,
        *,
        control_hz: int = 10,
        processes: Sequence[str] = PROCESSES,
    ) -> None:
        """``processes`` are the run's: the simulator, the recorder and one agent per robot of
        the scenario's team (PROCESSES: a table-form scenario's)."""
        if receiver not in processes:
            raise ValueError(f"unknown receiver {receiver!r}; processes: {', '.join(processes)}")
        if control_hz <= 0:
            raise ValueError(f"control_hz must be > 0, not {control_hz}")
        self.plan = plan
        self.receiver = receiver
        self.seed = seed + plan.seed_offset
        compiled = (compile_rule(r, receiver, self.seed, control_hz, processes) for r in plan.rules)
        self._rules = tuple(c for c in compiled if c is not None)
        self._by_key: dict[tuple[str, str], tuple[CompiledRule, ...]] = {}
        self._period_ns = 1_000_000_000 // control_hz
        self._freezes = tuple(r for r in self._rules if isinstance(r, FreezeRule))

    @property
    def active(self) -> bool:
        """False when no rule can ever touch this receiver: the caller may skip the engine."""
        return bool(self._rules)

    @property
    def can_silence(self) -> bool:
        """Whether any freeze can make a sender silent for this receiver (else silent is False)."""
        return bool(self._freezes)

    def silent(self, sender: str, tick: int) -> bool:
        """True when nothing ``sender`` sends stamped at ``tick`` can reach this receiver.

        A frozen process sends nothing while it is stopped, so a lockstep receiver cannot learn
        from a dropped message that the tick is settled: it asks here instead.
        """
        t = tick * self._period_ns / 1e9  # the stamp the simulator gives tick ``tick``
        return any(f.active_at(t) and sender in f.cut_from for f in self._freezes)

    def rules_for(self, key_rel: str, sender: str) -> tuple[CompiledRule, ...]:
        # Keys repeat every tick: match each (key, sender) against the plan only once.
        found = self._by_key.get((key_rel, sender))
        if found is None:
            found = tuple(c for c in self._rules if c.matches(key_rel, sender))
            self._by_key[(key_rel, sender)] = found
        return found

    def on_message(
        self, key_rel: str, sender: str, seq: int, tick: int, sim_time_s: float
    ) -> Decision:
        """The fate of one message; ``key_rel`` is its key without ``pushwatch/<run-id>/``."""
        rules = self.rules_for(key_rel, sender)
        if not rules:
            return DELIVER
        msg = MessageId(key_rel, sender, seq, tick, sim_time_s)
        effects = [e for c in rules if c.active_at(sim_time_s) and (e := c.decide(msg)) is not None]
        return combine(msg, effects)


def relative_key(key: str, prefix: str) -> str:
    """``pushwatch/<run-id>/agent/x/cmd`` -> ``agent/x/cmd`` (a key outside the prefix as is)."""
    head = prefix.rstrip("/") + "/"
    return key[len(head) :] if key.startswith(head) else key
