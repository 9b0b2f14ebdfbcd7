"""Fault plan files: TOML decoded into frozen Structs, unknown fields forbidden.

A plan is addressed by name (a file shipped in ``pushwatch/faults/plans/``) or by path. A bad
file raises :class:`FaultPlanError` whose one-line message names the file, the field path and
what was expected, in the style of :mod:`bus_schemas.scenario`.

Every ``[[rule]]`` has exactly one action. Message actions (drop, delay, duplicate, reorder,
partition) are decided on the receiving side by :class:`pushwatch.faults.engine.FaultEngine`;
process actions (kill, freeze) are a schedule for the launcher
(:func:`pushwatch.faults.schedule.process_faults`); world actions (push: an external push on
the box, as a scenario's ``[[disturbances.push]]``) are applied by the simulator's world at the
tick their time has come (:meth:`FaultPlan.pushes`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from bus_schemas import scenario_checks
from bus_schemas.files import ConfigError, ShippedFiles
from bus_schemas.keys import LAUNCHER, PUSHER_LEFT, PUSHER_RIGHT, SIMULATOR, WATCHER
from bus_schemas.scenario import Push, Scenario

RECORDER = "recorder"
# The processes of a table-form scenario's run. A run's processes are the simulator, the
# recorder and one agent per robot of its scenario's team (bus_schemas/team.py): a plan names
# robots by id, and :func:`checked_against` holds its names to the scenario's team.
PROCESSES = (SIMULATOR, WATCHER, PUSHER_LEFT, PUSHER_RIGHT, RECORDER)
NOT_AGENTS = (SIMULATOR, RECORDER)
# Who else may send (a rule's ``senders``): the launcher's events.
OTHER_SENDERS = (LAUNCHER,)

# A process by name: the simulator, the recorder or a robot's id (a key chunk, as RobotId).
# Only agents are killed or frozen: the simulator is the run's clock and the recorder its
# witness; killing either ends what the run is for (a recorder restart would clobber its file).
_PROCESS_PATTERN = r"^[A-Za-z0-9_.-]+$"
_AGENT_PATTERN = r"^(?!(sim|recorder|launcher|view)$)[A-Za-z0-9_.-]+$"
ProcessName = Annotated[str, Meta(min_length=1, max_length=64, pattern=_PROCESS_PATTERN)]
AgentName = Annotated[str, Meta(min_length=1, max_length=64, pattern=_AGENT_PATTERN)]
Probability = Annotated[float, Meta(ge=0.0, le=1.0)]
Seconds = Annotated[float, Meta(ge=0.0)]  # inf allowed: "for ever"
PositiveSeconds = Annotated[float, Meta(gt=0.0, le=1.0e6)]
Ticks = Annotated[int, Meta(ge=0, le=100_000)]
Millis = Annotated[float, Meta(ge=0.0, le=1.0e7)]
RuleName = Annotated[str, Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
KeyExpr = Annotated[str, Meta(min_length=1, max_length=256)]
Processes = Annotated[list[ProcessName], Meta(min_length=1)]

_KEY_CHUNK = re.compile(r"^(\*\*|\*|(?:[A-Za-z0-9_.-]|\$\*)+)$")
MESSAGE_ACTIONS = ("drop", "delay", "duplicate", "reorder", "partition")
PROCESS_ACTIONS = ("kill", "freeze")
WORLD_ACTIONS = ("push",)
ACTIONS = MESSAGE_ACTIONS + PROCESS_ACTIONS + WORLD_ACTIONS


class Spec(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of every fault plan table."""


class GilbertElliott(Spec, frozen=True, kw_only=True):
    """Two-state burst loss, as netem's ``gemodel p r 1-h 1-k``; stepped once per message."""

    p_good_to_bad: Probability
    p_bad_to_good: Probability
    loss_good: Probability = 0.0
    loss_bad: Probability = 1.0


class Drop(Spec, frozen=True, kw_only=True):
    probability: Probability | None = None
    gilbert_elliott: GilbertElliott | None = None


class Delay(Spec, frozen=True, kw_only=True):
    """``ticks ± jitter_ticks`` in lockstep, ``ms ± jitter_ms`` in realtime (uniform jitter).

    Give either pair or both; the missing one is derived through the scenario's control rate.
    """

    ticks: Ticks | None = None
    jitter_ticks: Ticks | None = None
    ms: Millis | None = None
    jitter_ms: Millis | None = None


class Duplicate(Spec, frozen=True, kw_only=True):
    probability: Probability


class Reorder(Spec, frozen=True, kw_only=True):
    """Hold a message and deliver it right after the next one of the same key and sender.

    ``max_hold_ticks`` bounds the hold when no next message comes (the sender stopped).
    """

    probability: Probability
    max_hold_ticks: Annotated[int, Meta(ge=1, le=100_000)] = 10


class Partition(Spec, frozen=True, kw_only=True):
    """``process`` cut off from ``others`` (default: every process but itself and the recorder).

    Both directions are dropped: from the process to the others and back.
    """

    process: ProcessName
    others: Processes | None = None


class Kill(Spec, frozen=True, kw_only=True):
    process: AgentName
    at_s: Seconds
    restart_after_s: PositiveSeconds | None = None  # None: killed for good


class Freeze(Spec, frozen=True, kw_only=True):
    """SIGSTOP at ``at_s``, SIGCONT ``for_s`` later: a process that hangs and comes back."""

    process: AgentName
    at_s: Seconds
    for_s: PositiveSeconds


class Rule(Spec, frozen=True, kw_only=True):
    """One fault. Unset filters mean: every key / every sender / every process but the recorder.

    ``scope = "link"`` (default) draws per receiver, like independent radio links;
    ``"sender"`` draws once per message, so every receiver loses the same messages.
    """

    name: RuleName
    keys: Annotated[list[KeyExpr], Meta(min_length=1)] | None = None
    senders: Processes | None = None
    receivers: Processes | None = None
    scope: Literal["link", "sender"] | None = None
    start_s: Seconds | None = None
    end_s: Seconds | None = None
    drop: Drop | None = None
    delay: Delay | None = None
    duplicate: Duplicate | None = None
    reorder: Reorder | None = None
    partition: Partition | None = None
    kill: Kill | None = None
    freeze: Freeze | None = None
    push: Push | None = None

    @property
    def action(self) -> str:
        """The name of the one action set (validated on load)."""
        return next(a for a in ACTIONS if getattr(self, a) is not None)

    @property
    def is_process_fault(self) -> bool:
        return self.kill is not None or self.freeze is not None

    @property
    def is_world_fault(self) -> bool:
        """A fault the simulator's world applies itself (a push), not one on messages."""
        return self.push is not None

    @property
    def window(self) -> tuple[float, float]:
        """[start_s, end_s) in simulation seconds."""
        start = 0.0 if self.start_s is None else self.start_s
        return start, math.inf if self.end_s is None else self.end_s

    @property
    def key_exprs(self) -> tuple[str, ...]:
        return tuple(self.keys) if self.keys is not None else ("**",)

    @property
    def receiver_set(self) -> frozenset[str] | None:
        """The receivers it names; None: every process but the recorder (the recorder keeps
        the truth of what was sent: rules reach it only when they name it)."""
        return None if self.receivers is None else frozenset(self.receivers)

    def reaches(self, receiver: str) -> bool:
        """Whether the rule's decisions apply to what ``receiver`` receives."""
        named = self.receiver_set
        return receiver != RECORDER if named is None else receiver in named


class FaultPlan(Spec, frozen=True, kw_only=True):
    description: str = ""
    # Added to the run's seed: the same run seed with another plan draw (a second "trial").
    seed_offset: Annotated[int, Meta(ge=-(2**62), le=2**62)] = 0
    rules: list[Rule] = msgspec.field(default_factory=list, name="rule")

    @classmethod
    def empty(cls) -> FaultPlan:
        return cls()

    @property
    def message_rules(self) -> tuple[Rule, ...]:
        return tuple(r for r in self.rules if not (r.is_process_fault or r.is_world_fault))

    @property
    def pushes(self) -> tuple[tuple[str, Push], ...]:
        """The push rules as (rule name, push), in file order: for ``World(extra_pushes=)``."""
        return tuple((r.name, r.push) for r in self.rules if r.push is not None)

    @property
    def process_rules(self) -> tuple[Rule, ...]:
        return tuple(r for r in self.rules if r.is_process_fault)


class FaultPlanError(ConfigError):
    """A fault plan that cannot be used; the message is one line meant for the user."""


SHIPPED = ShippedFiles("pushwatch.faults", "plans", "fault plan", FaultPlanError)


def builtin_names() -> list[str]:
    """The shipped plans, by name (``pushwatch run SCENARIO --faults NAME``)."""
    return SHIPPED.names()


def resolve(name_or_path: str) -> Path:
    """A shipped plan by name, or a file by path."""
    return SHIPPED.resolve(name_or_path)


def load(name_or_path: str | Path) -> FaultPlan:
    return _decode(*SHIPPED.read(str(name_or_path)))


def loads(text: str, source: str = "<fault plan>") -> FaultPlan:
    """A plan from TOML text (e.g. the copy a recording carries); ``source`` names it."""
    return _decode(text.encode(), source)


_NAME_FIELD = re.compile(r"\.(process|others|senders|receivers|processes)(\[\d+\])?`$")
_NAMES_EXPECTED = {
    f"Expected `str` matching regex {_AGENT_PATTERN!r}": (
        "Expected a robot's id (only agents are killed or frozen: not sim, recorder, launcher "
        "or view)"
    ),
    f"Expected `str` matching regex {_PROCESS_PATTERN!r}": (
        "Expected sim, recorder or a robot's id (letters, digits, '_', '.', '-')"
    ),
}


def explain_names(message: str) -> str:
    """msgspec's message for a process name that is not one, in words (not its regex); for
    every file that names processes (plans, hunt spaces)."""
    if _NAME_FIELD.search(message) is None:
        return message
    for regex, words in _NAMES_EXPECTED.items():
        message = message.replace(regex, words)
    return message


def _decode(raw: bytes, source: str) -> FaultPlan:
    plan = SHIPPED.decode(raw, source, FaultPlan, explain_names)
    problem = _first_problem(plan)
    if problem is not None:
        field, what = problem
        raise FaultPlanError(f"{source}: `{field}` {what}")
    return plan


# ---- checks that span fields: msgspec validates each field, these relate several

Problem = tuple[str, str]  # (field path, what is wrong)


def _first_problem(plan: FaultPlan) -> Problem | None:
    seen: dict[str, int] = {}
    for i, rule in enumerate(plan.rules):
        at = f"$.rule[{i}]"
        if rule.name in seen:
            return f"{at}.name", f"{rule.name!r} is already the name of `$.rule[{seen[rule.name]}]`"
        seen[rule.name] = i
        problem = _rule_problem(rule, at)
        if problem is not None:
            return problem
    return _overlapping_process_faults(plan)


def _rule_problem(rule: Rule, at: str) -> Problem | None:
    actions = [a for a in ACTIONS if getattr(rule, a) is not None]
    if len(actions) != 1:
        found = ", ".join(actions) if actions else "none"
        return at, f"needs exactly one action of {', '.join(ACTIONS)} (found: {found})"
    action = actions[0]
    if action in PROCESS_ACTIONS:
        return _process_rule_problem(rule, at, action)
    if rule.push is not None:
        return _push_rule_problem(rule, at)
    if rule.keys is None and action != "partition":
        return f"{at}.keys", f"is required for a {action} rule (e.g. ['agent/watcher/perception'])"
    for j, expr in enumerate(rule.keys or ()):
        what = _key_problem(expr)
        if what is not None:
            return f"{at}.keys[{j}]", what
    start, end = rule.window
    if not start < end:
        return f"{at}.end_s", f"({end}) must be later than start_s ({start})"
    return _action_problem(rule, at)


def _process_rule_problem(rule: Rule, at: str, action: str) -> Problem | None:
    # A process fault has its own time (at_s); message filters would be silently ignored.
    for name in ("keys", "senders", "receivers", "scope", "start_s", "end_s"):
        if getattr(rule, name) is not None:
            return f"{at}.{name}", f"does not apply to a {action} rule (it has {action}.at_s)"
    return None


def _push_rule_problem(rule: Rule, at: str) -> Problem | None:
    """A push acts on the world at its own time (push.at_s): message filters do not apply.

    What relates it to a scenario (a point on the box, the speed it gives) is checked when the
    simulator loads both (scenario_checks.push_problems)."""
    for name in ("keys", "senders", "receivers", "scope", "start_s", "end_s"):
        if getattr(rule, name) is not None:
            return f"{at}.{name}", "does not apply to a push rule (it has push.at_s)"
    assert rule.push is not None
    problem = next(scenario_checks.push_problems(rule.push, f"{at}.push", None), None)
    if problem is not None:
        # push_problems names the field itself: "`$.rule[0].push` needs ..."
        field, _, what = problem.removeprefix("`").partition("` ")
        return field, what
    return None


def checked_against(plan: FaultPlan, scenario: Scenario, source: str | Path) -> FaultPlan:
    """``plan`` if every process it names is one of the scenario's run (the simulator, the
    recorder, a robot of its team); FaultPlanError naming the field if not. A scenario of
    several teams takes no plan yet (the fault layer's keys are one team's)."""
    if scenario.teams:
        raise FaultPlanError(
            f"{source}: scenario {scenario.name} has several teams (`$.teams`): fault plans "
            "are built for one team's keys; expected a scenario of one team"
        )
    robots = tuple(robot.id for robot in scenario.team)
    known = (*NOT_AGENTS, *OTHER_SENDERS, *robots)
    for i, rule in enumerate(plan.rules):
        for at, name in _named_processes(rule, f"$.rule[{i}]"):
            if name not in known:
                raise FaultPlanError(
                    f"{source}: `{at}` ({name!r}) is no process of scenario {scenario.name}: "
                    f"expected sim, recorder or a robot of its team ({', '.join(robots)})"
                )
    return plan


def _named_processes(rule: Rule, at: str) -> Iterator[tuple[str, str]]:
    for j, name in enumerate(rule.senders or ()):
        yield f"{at}.senders[{j}]", name
    for j, name in enumerate(rule.receivers or ()):
        yield f"{at}.receivers[{j}]", name
    if rule.kill is not None:
        yield f"{at}.kill.process", rule.kill.process
    if rule.freeze is not None:
        yield f"{at}.freeze.process", rule.freeze.process
    if rule.partition is not None:
        yield f"{at}.partition.process", rule.partition.process
        for j, name in enumerate(rule.partition.others or ()):
            yield f"{at}.partition.others[{j}]", name


def plan_pushes_checked(
    plan: FaultPlan, scenario: Scenario, source: str | Path
) -> tuple[tuple[str, Push], ...]:
    """The plan's pushes, checked against the scenario they are to act in (a point on its box,
    a speed it can take, a time inside the run), after the processes it names
    (:func:`checked_against`); FaultPlanError naming the plan's rule if not."""
    checked_against(plan, scenario, source)
    for i, rule in enumerate(plan.rules):
        if rule.push is None:
            continue
        problem = next(
            scenario_checks.push_problems(rule.push, f"$.rule[{i}].push", scenario), None
        )
        if problem is not None:
            raise FaultPlanError(f"{source}: {problem} (scenario {scenario.name})")
    return plan.pushes


def key_problem(expr: str) -> str | None:
    """What is wrong with a rule's key expression, or None (also for files that hold keys)."""
    return _key_problem(expr)


def _key_problem(expr: str) -> str | None:
    if expr.startswith("pushwatch/") or expr.startswith("/"):
        return f"({expr!r}) is relative to pushwatch/<run-id>/: leave the prefix out"
    chunks = expr.split("/")
    if not all(_KEY_CHUNK.match(c) for c in chunks):
        return f"({expr!r}) is not a key expression: chunks of letters, digits, '_.-', '*', '**'"
    if chunks[0] == "alive":
        return f"({expr!r}): liveliness tokens are not messages; use a kill or partition rule"
    return None


def _action_problem(rule: Rule, at: str) -> Problem | None:
    if rule.drop is not None:
        d = rule.drop
        if (d.probability is None) == (d.gilbert_elliott is None):
            return f"{at}.drop", "needs exactly one of probability or gilbert_elliott"
    if rule.delay is not None:
        return _delay_problem(rule.delay, f"{at}.delay")
    if rule.partition is not None:
        p = rule.partition
        for name in ("senders", "receivers"):
            if getattr(rule, name) is not None:
                return f"{at}.{name}", "does not apply to a partition (it has process and others)"
        if p.others is not None and p.process in p.others:
            return f"{at}.partition.others", f"must not list the partitioned process {p.process}"
    return None


def _delay_problem(d: Delay, at: str) -> Problem | None:
    if d.ticks is None and d.ms is None:
        return at, "needs ticks (lockstep) or ms (realtime), or both"
    for base, jitter in (("ticks", "jitter_ticks"), ("ms", "jitter_ms")):
        b, j = getattr(d, base), getattr(d, jitter)
        if j is not None and b is None:
            return f"{at}.{jitter}", f"needs {base}"
        # Jitter is ± around the base: more than the base would clip at zero and bias the mean.
        if j is not None and j > b:
            return f"{at}.{jitter}", f"({j}) must not exceed {base} ({b})"
    return None


def _overlapping_process_faults(plan: FaultPlan) -> Problem | None:
    """One process cannot be killed and frozen at once: the launcher could do neither right."""
    spans: dict[str, tuple[int, float, float]] = {}
    intervals = [(i, *_process_span(r)) for i, r in enumerate(plan.rules) if r.is_process_fault]
    for i, process, start, end in sorted(intervals, key=lambda x: (x[2], x[0])):
        previous = spans.get(process)
        if previous is not None and start < previous[2]:
            return (
                f"$.rule[{i}]",
                f"overlaps `$.rule[{previous[0]}]`: {process} already has a process fault then",
            )
        spans[process] = (i, start, end)
    return None


def _process_span(rule: Rule) -> tuple[str, float, float]:
    if rule.kill is not None:
        k = rule.kill
        end = math.inf if k.restart_after_s is None else k.at_s + k.restart_after_s
        return k.process, k.at_s, end
    assert rule.freeze is not None
    f = rule.freeze
    return f.process, f.at_s, f.at_s + f.for_s
