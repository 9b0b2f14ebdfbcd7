"""The receive-side decision engine: deterministic, order-free, and each action as configured."""

from __future__ import annotations

import itertools
import random

import pytest

from pushwatch.faults import DELIVER, Action, Decision, FaultEngine, relative_key
from pushwatch.faults.draws import Draws
from tests.faults.helpers import PERCEPTION, decide, drop_rule, plan

KEYS = [
    PERCEPTION,
    "agent/pusher_l/state",
    "agent/pusher_r/state",
    "sim/pusher_l/pose",
    "sim/clock",
]
SENDER = {
    PERCEPTION: "watcher",
    "agent/pusher_l/state": "pusher_l",
    "agent/pusher_r/state": "pusher_r",
}
MIXED = plan(
    f"""
[[rule]]
name = "loss"
keys = ["agent/**"]
drop = {{ probability = 0.2 }}

[[rule]]
name = "bursts"
keys = ["sim/*/pose"]
drop = {{ gilbert_elliott = {{ p_good_to_bad = 0.1, p_bad_to_good = 0.3 }} }}

[[rule]]
name = "lag"
keys = ["{PERCEPTION}", "sim/clock"]
delay = {{ ticks = 2, jitter_ticks = 2 }}

[[rule]]
name = "twice"
keys = ["**"]
duplicate = {{ probability = 0.1 }}

[[rule]]
name = "swap"
keys = ["agent/*/state"]
reorder = {{ probability = 0.1 }}
"""
)


def messages(ticks: int) -> list[tuple[str, str, int, int]]:
    return [(k, SENDER.get(k, "sim"), t, t) for t in range(ticks) for k in KEYS]


def decisions(
    engine: FaultEngine, msgs: list[tuple[str, str, int, int]]
) -> dict[tuple[str, int], Decision]:
    return {(k, seq): engine.on_message(k, s, seq, tick, tick / 10) for k, s, seq, tick in msgs}


def test_same_inputs_give_the_same_decisions() -> None:
    msgs = messages(300)
    first = decisions(FaultEngine(MIXED, 42, "pusher_l"), msgs)
    again = decisions(FaultEngine(MIXED, 42, "pusher_l"), msgs)
    assert first == again
    assert {d.action for d in first.values()} == set(Action)  # every action happened


def test_decisions_do_not_depend_on_the_arrival_order_across_keys() -> None:
    msgs = messages(300)
    in_order = decisions(FaultEngine(MIXED, 42, "pusher_l"), msgs)
    for trial in range(3):
        # Shuffle across keys while each key keeps its own order (as a FIFO link does) ...
        per_key = {k: [m for m in msgs if m[0] == k] for k in KEYS}
        rng = random.Random(trial)
        shuffled: list[tuple[str, str, int, int]] = []
        while any(per_key.values()):
            key = rng.choice([k for k, v in per_key.items() if v])
            shuffled.append(per_key[key].pop(0))
        assert decisions(FaultEngine(MIXED, 42, "pusher_l"), shuffled) == in_order
    # ... and even in any order at all (a late joiner, a reordered message).
    anything = msgs[:]
    random.Random(9).shuffle(anything)
    assert decisions(FaultEngine(MIXED, 42, "pusher_l"), anything) == in_order


def test_seed_receiver_and_seed_offset_change_the_draws() -> None:
    msgs = messages(200)
    base = decisions(FaultEngine(MIXED, 42, "pusher_l"), msgs)
    assert decisions(FaultEngine(MIXED, 43, "pusher_l"), msgs) != base
    assert decisions(FaultEngine(MIXED, 42, "pusher_r"), msgs) != base
    shifted = plan("seed_offset = 1\n" + drop_rule(0.3))
    unshifted = plan(drop_rule(0.3))
    assert decisions(FaultEngine(shifted, 42, "pusher_l"), msgs) == decisions(
        FaultEngine(unshifted, 43, "pusher_l"), msgs
    )


def test_drop_rate_matches_the_probability() -> None:
    engine = FaultEngine(plan(drop_rule(0.1)), 0, "pusher_l")
    lost = sum(decide(engine, seq).action is Action.DROP for seq in range(10_000))
    assert lost == 977  # this seed's exact count; a binomial(10000, 0.1) is 1000 ± 30
    for p in (0.0, 0.3, 0.5, 1.0):
        engine = FaultEngine(plan(drop_rule(p)), 7, "pusher_r")
        lost = sum(decide(engine, seq).action is Action.DROP for seq in range(10_000))
        assert abs(lost - p * 10_000) <= 4 * (10_000 * p * (1 - p)) ** 0.5 + 1e-9, (p, lost)


def test_a_smaller_drop_probability_loses_a_subset_of_the_messages() -> None:
    """Same rule name and seed: the sweep's curves compare the same messages."""
    lost = {}
    for p in (0.1, 0.2, 0.4):
        engine = FaultEngine(plan(drop_rule(p)), 3, "pusher_l")
        lost[p] = {s for s in range(2000) if decide(engine, s).action is Action.DROP}
    assert lost[0.1] <= lost[0.2] <= lost[0.4]


def test_link_scope_draws_per_receiver_sender_scope_once_per_message() -> None:
    def lost(text: str, receiver: str) -> set[int]:
        engine = FaultEngine(plan(text), 5, receiver)
        return {s for s in range(2000) if decide(engine, s).action is Action.DROP}

    link = drop_rule(0.3)
    assert lost(link, "pusher_l") != lost(link, "pusher_r")
    shared = drop_rule(0.3, scope='"sender"')
    assert lost(shared, "pusher_l") == lost(shared, "pusher_r")


def _bursts(engines: list[FaultEngine], n: int) -> tuple[float, float]:
    """Loss rate and mean length of a run of losses, pooled over the engines."""
    lost_total, runs = 0, []
    for engine in engines:
        lost = [decide(engine, s).action is Action.DROP for s in range(n)]
        lost_total += sum(lost)
        runs += [len(list(g)) for bad, g in itertools.groupby(lost) if bad]
    return lost_total / (n * len(engines)), sum(runs) / len(runs)


def test_gilbert_elliott_losses_come_in_bursts_of_mean_length_one_over_r() -> None:
    ge = plan(
        f'[[rule]]\nname = "b"\nkeys = ["{PERCEPTION}"]\n'
        "drop = { gilbert_elliott = { p_good_to_bad = 0.02, p_bad_to_good = 0.2 } }"
    )
    # Four seeds of 100 000 messages: some 7 000 bursts, the mean within ±0.06 (1 sigma).
    rate, burst = _bursts([FaultEngine(ge, seed, "pusher_l") for seed in range(4)], 100_000)
    assert burst == pytest.approx(1 / 0.2, rel=0.05)
    assert rate == pytest.approx(0.02 / (0.02 + 0.2), rel=0.05)
    # The same long-run loss as independent drops, which come one at a time.
    rate_b, burst_b = _bursts([FaultEngine(plan(drop_rule(rate)), 1, "pusher_l")], 100_000)
    assert rate_b == pytest.approx(rate, rel=0.05) and burst_b < 1.2


def test_gilbert_elliott_partial_loss_in_each_state() -> None:
    ge = plan(
        f'[[rule]]\nname = "b"\nkeys = ["{PERCEPTION}"]\n'
        "drop = { gilbert_elliott = { p_good_to_bad = 0.0, p_bad_to_good = 0.5, loss_good = 0.25 } }"
    )
    rate, _ = _bursts([FaultEngine(ge, 1, "pusher_l")], 20_000)  # never leaves the good state
    assert rate == pytest.approx(0.25, abs=0.015)


def test_gilbert_elliott_chain_is_a_function_of_seq_whatever_was_seen_before() -> None:
    ge = plan(
        f'[[rule]]\nname = "b"\nkeys = ["{PERCEPTION}"]\n'
        "drop = { gilbert_elliott = { p_good_to_bad = 0.05, p_bad_to_good = 0.2 } }"
    )
    seqs = list(range(3000))
    reference = {s: decide(FaultEngine(ge, 2, "pusher_l"), s) for s in (0, 1, 1500, 2999)}
    in_order = {s: decide(e, s) for e in [FaultEngine(ge, 2, "pusher_l")] for s in seqs}
    assert all(in_order[s] == d for s, d in reference.items())  # a fresh engine per seq agrees
    sparse = FaultEngine(ge, 2, "pusher_l")  # a receiver that saw only every 7th message
    assert all(decide(sparse, s) == in_order[s] for s in seqs[::7])
    backwards = FaultEngine(ge, 2, "pusher_l")
    assert all(decide(backwards, s) == in_order[s] for s in reversed(seqs))


def test_time_window_is_half_open_in_message_sim_time() -> None:
    engine = FaultEngine(plan(drop_rule(1.0, start_s="10.0", end_s="13.0")), 0, "pusher_l")
    dropped = [t for t in range(200) if decide(engine, t).action is Action.DROP]
    assert dropped == list(range(100, 130))  # 10.0 s <= tick / 10 < 13.0 s


def test_sender_and_receiver_filters() -> None:
    text = (
        '[[rule]]\nname = "x"\nkeys = ["agent/*/state"]\nsenders = ["pusher_l"]\n'
        'receivers = ["pusher_r"]\ndrop = { probability = 1.0 }'
    )
    at_r = FaultEngine(plan(text), 0, "pusher_r")
    assert decide(at_r, 1, key="agent/pusher_l/state", sender="pusher_l").action is Action.DROP
    assert decide(at_r, 1, key="agent/pusher_r/state", sender="pusher_r") is DELIVER
    at_l = FaultEngine(plan(text), 0, "pusher_l")
    assert not at_l.active
    assert decide(at_l, 1, key="agent/pusher_l/state", sender="pusher_l") is DELIVER


def test_keys_match_as_zenoh_key_expressions() -> None:
    engine = FaultEngine(
        plan('[[rule]]\nname = "x"\nkeys = ["sim/*/pose"]\ndrop = { probability = 1 }'),
        0,
        "watcher",
    )
    assert decide(engine, 0, key="sim/watcher/pose", sender="sim").action is Action.DROP
    assert decide(engine, 0, key="sim/watcher/lidar", sender="sim") is DELIVER
    assert decide(engine, 0, key="sim/clock", sender="sim") is DELIVER


def test_the_recorder_is_exempt_unless_named() -> None:
    everything = '[[rule]]\nname = "x"\nkeys = ["**"]\ndrop = { probability = 1.0 }'
    recorder = FaultEngine(plan(everything), 0, "recorder")
    assert not recorder.active and decide(recorder, 3) is DELIVER
    for receiver in ("sim", "watcher", "pusher_l", "pusher_r"):
        assert decide(FaultEngine(plan(everything), 0, receiver), 3).action is Action.DROP
    named = FaultEngine(plan(everything + '\nreceivers = ["recorder"]'), 0, "recorder")
    assert decide(named, 3).action is Action.DROP
    partition = plan('[[rule]]\nname = "p"\npartition = { process = "watcher" }')
    assert not FaultEngine(partition, 0, "recorder").active


def test_partition_drops_both_directions_and_nothing_else() -> None:
    cut = plan(
        '[[rule]]\nname = "p"\nstart_s = 10\nend_s = 13\n'
        'partition = { process = "watcher", others = ["pusher_l", "sim"] }'
    )
    watcher = FaultEngine(cut, 0, "watcher")
    pusher_l = FaultEngine(cut, 0, "pusher_l")
    pusher_r = FaultEngine(cut, 0, "pusher_r")
    sim = FaultEngine(cut, 0, "sim")
    t = 110  # 11 s
    # to the watcher, from the others
    assert decide(watcher, t, key="sim/clock", sender="sim").action is Action.DROP
    assert decide(watcher, t, key="agent/pusher_l/state", sender="pusher_l").action is Action.DROP
    assert decide(watcher, t, key="agent/pusher_r/state", sender="pusher_r") is DELIVER
    # from the watcher, to the others
    drop = decide(pusher_l, t, key=PERCEPTION, sender="watcher")
    assert drop.action is Action.DROP and drop.faults[0].kind == "partition"
    assert decide(sim, t, key="agent/watcher/cmd", sender="watcher").action is Action.DROP
    assert decide(pusher_r, t, key=PERCEPTION, sender="watcher") is DELIVER
    # between the others, and outside the window
    assert decide(pusher_l, t, key="sim/clock", sender="sim") is DELIVER
    assert decide(pusher_l, 130, key=PERCEPTION, sender="watcher") is DELIVER
    assert decide(pusher_l, 99, key=PERCEPTION, sender="watcher") is DELIVER


def test_partition_from_all_spares_the_recorder() -> None:
    cut = plan('[[rule]]\nname = "p"\npartition = { process = "pusher_r" }')
    at_r = FaultEngine(cut, 0, "pusher_r")
    for sender in ("sim", "watcher", "pusher_l"):
        assert decide(at_r, 0, key="x/y", sender=sender).action is Action.DROP
    assert (
        decide(FaultEngine(cut, 0, "recorder"), 0, key="agent/pusher_r/cmd", sender="pusher_r")
        is DELIVER
    )


def test_delay_holds_until_the_message_tick_plus_the_delay() -> None:
    engine = FaultEngine(
        plan(f'[[rule]]\nname = "d"\nkeys = ["{PERCEPTION}"]\ndelay = {{ ticks = 2 }}'),
        0,
        "pusher_l",
    )
    d = decide(engine, 5, tick=40)
    assert (d.action, d.release_tick) == (Action.HOLD, 42)
    assert d.delay_s == pytest.approx(0.2)
    assert (
        d.rule == "d"
        and "until tick 42" in d.detail
        and "seq 5 tick 40 watcher->pusher_l" in d.detail
    )


def test_delay_jitter_is_uniform_around_the_base() -> None:
    text = f'[[rule]]\nname = "d"\nkeys = ["{PERCEPTION}"]\ndelay = {{ ticks = 3, jitter_ticks = 2, ms = 300, jitter_ms = 100 }}'
    engine = FaultEngine(plan(text), 0, "pusher_l")
    holds = [decide(engine, s) for s in range(5000)]
    ticks = [h.release_tick - s for s, h in enumerate(holds) if h.release_tick is not None]
    assert len(ticks) == 5000 and set(ticks) == {1, 2, 3, 4, 5}
    assert sum(ticks) / len(ticks) == pytest.approx(3.0, abs=0.05)
    seconds = [h.delay_s for h in holds]
    assert min(seconds) >= 0.2 and max(seconds) <= 0.4
    assert sum(seconds) / len(seconds) == pytest.approx(0.3, abs=0.005)


def test_delay_in_ms_only_rounds_up_to_ticks_at_the_control_rate() -> None:
    text = f'[[rule]]\nname = "d"\nkeys = ["{PERCEPTION}"]\ndelay = {{ ms = 150 }}'
    assert decide(FaultEngine(plan(text), 0, "pusher_l"), 0, tick=10).release_tick == 12
    assert (
        decide(FaultEngine(plan(text), 0, "pusher_l", control_hz=20), 0, tick=10).release_tick == 13
    )
    exact = f'[[rule]]\nname = "d"\nkeys = ["{PERCEPTION}"]\ndelay = {{ ms = 300 }}'
    assert decide(FaultEngine(plan(exact), 0, "pusher_l"), 0, tick=10).release_tick == 13


def test_a_zero_delay_is_no_fault() -> None:
    text = f'[[rule]]\nname = "d"\nkeys = ["{PERCEPTION}"]\ndelay = {{ ticks = 0 }}'
    assert decide(FaultEngine(plan(text), 0, "pusher_l"), 3) is DELIVER


def test_duplicate_and_reorder_probabilities() -> None:
    text = (
        f'[[rule]]\nname = "twice"\nkeys = ["{PERCEPTION}"]\nduplicate = {{ probability = 0.25 }}\n'
        f'[[rule]]\nname = "swap"\nkeys = ["{PERCEPTION}"]\nreorder = {{ probability = 0.1, max_hold_ticks = 4 }}'
    )
    engine = FaultEngine(plan(text), 0, "pusher_l")
    ds = [decide(engine, s) for s in range(10_000)]
    assert sum(d.copies == 2 for d in ds) == pytest.approx(2500, abs=150)
    assert sum(d.reorder for d in ds) == pytest.approx(1000, abs=100)
    both = [d for d in ds if d.copies == 2 and d.reorder]
    assert both and all(d.action is Action.REORDER and len(d.faults) == 2 for d in both)
    assert all(d.reorder_max_ticks == 4 for d in ds if d.reorder)
    assert {d.faults[0].event_kind for d in ds if d.faults} == {"fault_duplicate", "fault_reorder"}


def test_rules_compose_drop_wins_delays_add() -> None:
    text = (
        f'[[rule]]\nname = "lag1"\nkeys = ["{PERCEPTION}"]\ndelay = {{ ticks = 1 }}\n'
        f'[[rule]]\nname = "lag2"\nkeys = ["agent/**"]\ndelay = {{ ticks = 2 }}\n'
        f'[[rule]]\nname = "twice"\nkeys = ["**"]\nduplicate = {{ probability = 1 }}\n'
    )
    d = decide(FaultEngine(plan(text), 0, "pusher_l"), 0, tick=10)
    assert (d.action, d.release_tick, d.copies) == (Action.HOLD, 13, 2)
    assert [f.rule for f in d.faults] == ["lag1", "lag2", "twice"]
    lossy = plan(text + drop_rule(1.0))
    d = decide(FaultEngine(lossy, 0, "pusher_l"), 0, tick=10)
    assert d.action is Action.DROP and [f.rule for f in d.faults] == ["loss"]


def test_a_kill_decides_no_message() -> None:
    text = '[[rule]]\nname = "k"\nkill = { process = "watcher", at_s = 1 }'
    for receiver in ("watcher", "pusher_l", "sim"):
        assert not FaultEngine(plan(text), 0, receiver).active  # liveliness tells everyone


FREEZE = '[[rule]]\nname = "hang"\nfreeze = { process = "pusher_r", at_s = 12, for_s = 1.5 }'


def test_a_freeze_loses_what_the_frozen_process_sends_and_hears_in_its_window() -> None:
    frozen = FaultEngine(plan(FREEZE), 0, "pusher_r")
    partner = FaultEngine(plan(FREEZE), 0, "pusher_l")
    sim = FaultEngine(plan(FREEZE), 0, "sim")
    for t in (120, 134):  # [12 s, 13.5 s)
        heard = decide(frozen, t, key="sim/clock", sender="sim")
        assert heard.action is Action.DROP and heard.faults[0].kind == "frozen"
        said = decide(sim, t, key="agent/pusher_r/cmd", sender="pusher_r")
        assert said.action is Action.DROP and said.faults[0].event_kind == "fault_frozen"
        assert decide(partner, t, key="agent/pusher_r/state", sender="pusher_r").action is (
            Action.DROP
        )
        # Between the others nothing changes.
        assert decide(partner, t, key=PERCEPTION, sender="watcher") is DELIVER
    for t in (119, 135):
        assert decide(frozen, t, key="sim/clock", sender="sim") is DELIVER
        assert decide(sim, t, key="agent/pusher_r/cmd", sender="pusher_r") is DELIVER


def test_a_freeze_spares_the_recorder() -> None:
    recorder = FaultEngine(plan(FREEZE), 0, "recorder")
    assert not recorder.active
    assert decide(recorder, 125, key="agent/pusher_r/cmd", sender="pusher_r") is DELIVER


def test_silent_says_which_ticks_of_a_sender_never_come() -> None:
    """What a lockstep receiver asks instead of waiting: a stopped process sends nothing."""
    partner = FaultEngine(plan(FREEZE), 0, "pusher_l")
    frozen = FaultEngine(plan(FREEZE), 0, "pusher_r")
    assert [t for t in range(115, 140) if partner.silent("pusher_r", t)] == list(range(120, 135))
    assert not any(partner.silent("watcher", t) for t in range(115, 140))
    # The frozen one hears nobody over the same ticks (the recorder sends nothing to hear).
    for sender in ("sim", "watcher", "pusher_l"):
        assert [t for t in range(115, 140) if frozen.silent(sender, t)] == list(range(120, 135))
    assert not FaultEngine(plan(""), 0, "sim").silent("pusher_r", 125)


def test_bad_receivers_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown receiver 'launcher'"):
        FaultEngine(plan(""), 0, "launcher")
    with pytest.raises(ValueError, match="control_hz"):
        FaultEngine(plan(""), 0, "sim", control_hz=0)


def test_relative_key() -> None:
    assert relative_key("pushwatch/r1/agent/watcher/perception", "pushwatch/r1") == PERCEPTION
    assert relative_key("pushwatch/r1/sim/clock", "pushwatch/r1/") == "sim/clock"
    assert relative_key("pushwatch/r2/sim/clock", "pushwatch/r1") == "pushwatch/r2/sim/clock"


def test_draws_are_stable_across_releases() -> None:
    """A change here would silently change every recorded fault run: pin a few values."""
    draws = Draws(0, "loss", "pusher_l")
    values = [draws.uniform("drop", PERCEPTION, "watcher", s, s) for s in range(3)]
    assert values == PINNED
    assert all(0.0 <= v < 1.0 for v in values)


PINNED = [0.3496990840476416, 0.5049077010636951, 0.08918708607785097]
