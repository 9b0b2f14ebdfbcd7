"""Figures and the animation: files are written, are valid PNG/GIF, and show what they should."""

from __future__ import annotations

from pathlib import Path

from PIL import Image

from pushwatch.analysis import style
from pushwatch.analysis.animation import frame_indices, write_animation
from pushwatch.analysis.figures import FIGURE_NAMES, write_figures
from pushwatch.analysis.metrics import compute_metrics
from pushwatch.analysis.timeline import TimedEvent, load_timeline
from tests.analysis import synthetic as syn

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_four_valid_pngs(recording: Path, tmp_path: Path) -> None:
    tl = load_timeline(recording)
    paths = write_figures(tl, compute_metrics(tl), tmp_path / "figs")
    assert [p.name for p in paths] == list(FIGURE_NAMES)
    for path in paths:
        assert path.read_bytes()[:8] == PNG_MAGIC
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            assert image.format == "PNG" and min(image.size) > 300


def test_figures_with_faults_and_a_lost_process(tmp_path: Path) -> None:
    opts = syn.Options(
        extra_events=[
            (8, "fault_injected", "drop agent/pusher_l/cmd"),
            (9, "fault_injected", "drop agent/pusher_l/cmd"),
            (30, "fault_injected", "delay agent/watcher/perception"),
            (32, "process_lost", "pusher_r lost its liveliness token"),
        ]
    )
    tl = load_timeline(syn.write_synthetic(tmp_path / "r.mcap", opts))
    assert [e.kind for e in tl.events].count("fault_injected") == 3
    for path in write_figures(tl, compute_metrics(tl), tmp_path / "figs"):
        assert path.stat().st_size > 0


def test_fault_events_group_into_windows() -> None:
    def event(tick: int, kind: str = "fault_injected") -> TimedEvent:
        return TimedEvent("e", tick, tick * syn.PERIOD_NS, kind, "sim", "")

    events = [event(8), event(9), event(30), event(31, "collision"), event(50, "fault_partition")]
    windows = style.fault_windows(events, 0.05)
    assert [(round(a, 3), round(b, 3), n) for a, b, n, _ in windows] == [
        (0.4, 0.5, 2),
        (1.5, 1.55, 1),
        (2.5, 2.55, 1),
    ]


def test_animation_is_a_gif_with_one_frame_per_quarter_second(
    recording: Path, tmp_path: Path
) -> None:
    tl = load_timeline(recording)
    assert frame_indices(tl) == [0, 5, 10, 15, 20, 25, 30, 35, 40]
    info = write_animation(tl, tmp_path / "run.gif")
    assert info.frames == 9 and info.bytes > 0
    with Image.open(info.path) as gif:
        assert gif.format == "GIF"
        assert getattr(gif, "n_frames", 1) == 9
        gif.seek(8)
        last = gif.convert("RGB")
    assert last.size == info.size_px


def test_long_runs_are_downsampled(recording: Path) -> None:
    tl = load_timeline(recording)
    picks = frame_indices(tl, frames_per_sim_s=100.0, max_frames=5)
    assert len(picks) <= 6 and picks[0] == 0 and picks[-1] == syn.TICKS


def _liveness(t_s: float, kind: str, detail: str) -> TimedEvent:
    return TimedEvent("events/sim", round(t_s * 10), round(t_s * 1e9), kind, "sim", detail)


def test_a_lost_process_is_shaded_until_it_is_back_not_to_the_runs_end() -> None:
    events = [
        _liveness(3.0, "process_lost", "watcher lost its liveliness token"),
        _liveness(3.5, "process_back", "pusher_l is back in sight"),  # another process
        _liveness(3.6, "process_back", "watcher is back in sight"),  # a 0.6 s blip
        _liveness(10.0, "process_lost", "pusher_r lost its liveliness token"),  # for good
        _liveness(12.0, "process_lost", "watcher lost its liveliness token"),
        _liveness(14.0, "process_back", "watcher is back in sight"),  # restarted
    ]
    assert style.lost_spans(events, 40.0) == [(3.0, 3.6), (10.0, 40.0), (12.0, 14.0)]
