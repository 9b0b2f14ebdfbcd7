"""The launcher's terminal display: a live status line while running, a table at the end."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.live import Live
from rich.table import Table

from pushwatch.terminal import human_console


class ProgressView:
    def __init__(self, scenario: str, *, enabled: bool) -> None:
        self.scenario = scenario
        self.enabled = enabled
        self.sim_time_s = 0.0
        self.distance_m = float("nan")
        self.deviation_m = 0.0
        self.modes: dict[str, str] = {}
        self._live: Live | None = None

    def __enter__(self) -> ProgressView:
        if self.enabled:
            self._live = Live(self._render(), console=Console(stderr=True), refresh_per_second=8)
            self._live.__enter__()
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._live is not None:
            self._live.__exit__(kind, err, tb)
            self._live = None

    def update_truth(self, sim_time_s: float, distance_m: float, deviation_m: float) -> None:
        self.sim_time_s, self.distance_m, self.deviation_m = sim_time_s, distance_m, deviation_m
        self._refresh()

    def update_mode(self, robot: str, mode: str) -> None:
        self.modes[robot] = mode
        self._refresh()

    def _refresh(self) -> None:
        if self._live is not None:
            self._live.update(self._render())

    def _render(self) -> Table:
        table = Table.grid(padding=(0, 2))
        modes = "  ".join(f"{robot}: [bold]{mode}[/]" for robot, mode in sorted(self.modes.items()))
        table.add_row(
            f"[cyan]{self.scenario}[/]",
            f"t = {self.sim_time_s:6.1f} s",
            f"to go {self.distance_m:5.2f} m",
            f"dev {self.deviation_m * 1000:5.1f} mm",
            modes,
        )
        return table

    @staticmethod
    def print_summary(result: dict[str, object], *, json_on_stdout: bool = False) -> None:
        """The run's summary for a person: on stderr when stdout carries the JSON report."""
        console = human_console(json_on_stdout=json_on_stdout)
        ok = bool(result.get("success"))
        title = f"pushwatch run: {'SUCCESS' if ok else 'FAILED'} — {result.get('reason')}"
        if result.get("recording_error"):
            title += " — the RECORDING FAILED (see recording_error)"
        table = Table(title=title)
        table.add_column("figure")
        table.add_column("value", justify="right")
        for key, value in result.items():
            if key in ("success", "reason"):
                continue
            table.add_row(key, _fmt(value))
        console.print(table)


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4f}"
    if isinstance(value, dict):  # per-process figures: one short line each
        return "\n".join(f"{name}: {_fmt(v)}" for name, v in value.items())
    if isinstance(value, list):  # e.g. the unplanned exits: one line each
        return "\n".join(str(v) for v in value) or "none"
    return str(value)
