"""channel_report: counts, rates and seq gaps per channel, read from a real recording file."""

from __future__ import annotations

import io
import json
from pathlib import Path

from rich.console import Console

from bus_schemas.header import Sequencer
from pushwatch.recording.inspect import (
    build_table,
    channel_report,
    recording_report,
    report_json,
)
from tests.recording.samples import (
    T0_NS,
    TICK_NS,
    Sent,
    record,
    record_old_style,
    run_messages,
    wheel_command,
)

CMD = "pushwatch/rec-test/agent/pusher_l/cmd"
CMD_TOPIC = "/agent/pusher_l/cmd"  # what a recording calls it


def commands(delivered: list[int]) -> list[Sent]:
    """What the bus delivered of one publisher's commands #0, #1, ...: the seqs ``delivered``.

    The publisher sends every message (Sequencer numbers them; message #n goes at tick n);
    the list says which of them arrived, in which order, and how often.
    """
    sequencer = Sequencer("pusher_l")
    published = [wheel_command(sequencer, tick) for tick in range(max(delivered) + 1)]
    return [
        Sent(CMD, published[seq], T0_NS + i * TICK_NS, seq * TICK_NS)
        for i, seq in enumerate(delivered)
    ]


def test_gap_in_seq_is_reported_with_its_range(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, commands([0, 1, 2, 5, 6]))

    [info] = channel_report(path)

    assert info.topic == CMD_TOPIC
    assert info.schema == "pushwatch.WheelCommand"
    assert info.count == 5
    assert info.missing == 2
    assert [(g.sender, g.first_seq, g.last_seq, g.missing) for g in info.gaps] == [
        ("pusher_l", 3, 4, 2)
    ]
    assert (info.duplicates, info.out_of_order) == (0, 0)


def test_duplicates_and_out_of_order_are_reported(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, commands([0, 1, 1, 3, 2, 4, 4]))

    [info] = channel_report(path)

    assert (info.duplicates, info.out_of_order, info.missing) == (2, 1, 0)


def test_a_clean_run_has_no_loss_and_the_right_rates(tmp_path: Path) -> None:
    sent = run_messages(101)  # 100 tick intervals of 50 ms
    path = tmp_path / "run.mcap"
    record(path, sent)

    report = recording_report(path)

    assert report.indexed
    assert report.totals.messages == len(sent)
    assert report.totals.channels == len({s.key for s in sent})
    assert report.totals.missing == report.totals.duplicates == report.totals.out_of_order == 0
    clock = next(c for c in report.channels if c.topic.endswith("/sim/clock"))
    assert clock.count == 101
    assert abs(clock.rate_hz - 20.0) < 0.1
    assert clock.senders == ["sim"]


def test_channels_without_headers_are_counted_not_checked(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, [Sent("pushwatch/x/alive/sim", b"", T0_NS, 0), Sent("raw", b"\xff", T0_NS + 1, 0)])
    infos = channel_report(path)
    assert [(i.count, i.no_header, i.missing, i.schema) for i in infos] == [
        (1, 1, 0, None),
        (1, 1, 0, None),
    ]


def test_json_and_table_show_the_gap(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, [*run_messages(3), *commands([0, 1, 2, 5, 6])])
    report = recording_report(path)

    data = json.loads(report_json(report))
    assert data["totals"]["missing"] == 2
    assert data["run_id"] == "rec-test"  # from the writer's metadata: no topic carries it
    cmd = next(c for c in data["channels"] if c["topic"] == CMD_TOPIC and c["missing"])
    assert cmd["gaps"] == [{"sender": "pusher_l", "first_seq": 3, "last_seq": 4, "missing": 2}]

    out = io.StringIO()
    Console(file=out, width=160, color_system=None).print(build_table(report))
    text = out.getvalue()
    assert "3–4" in text
    assert "/agent/pusher_l/cmd" in text
    assert "run rec-test" in text  # in the title


def test_an_older_file_with_whole_key_topics_reports_the_same(tmp_path: Path) -> None:
    sent = [*run_messages(3), *commands([0, 1, 2, 5, 6])]
    new, old = tmp_path / "new.mcap", tmp_path / "old.mcap"
    record(new, sent)
    record_old_style(old, sent)

    now, before = recording_report(new), recording_report(old)

    assert before.run_id == now.run_id == "rec-test"
    assert [c.topic for c in before.channels] == sorted({s.key for s in sent})
    assert [c.topic for c in now.channels] == sorted({s.topic for s in sent})
    strip = {c.topic: c for c in before.channels}
    for info in now.channels:
        was = strip[f"pushwatch/rec-test{info.topic}"]
        assert (was.count, was.missing, was.gaps, was.duplicates, was.out_of_order) == (
            info.count, info.missing, info.gaps, info.duplicates, info.out_of_order
        )  # fmt: skip
    assert before.log_time == "receive" and now.log_time == "receive"  # no recorder wrote them
    out = io.StringIO()
    Console(file=out, width=160, color_system=None).print(build_table(before))
    assert "pushwatch/rec-test/…" in out.getvalue()  # the shared prefix, once, in the title
