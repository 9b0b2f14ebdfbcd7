"""The launcher's terminal display: a live status line while running, a table at the end."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table

from pushwatch.launch.report import RunReport
from pushwatch.launch.summary import summary
from pushwatch.terminal import human_console


class ProgressView:
    def __init__(self, scenario: str, *, enabled: bool, limit_s: float | None = None) -> None:
        self.scenario = scenario
        self.enabled = enabled
        self.limit_s = limit_s  # the scenario's time limit: how far along the run is
        self.sim_time_s = 0.0
        self.start_distance_m: float | None = None  # the first distance to go seen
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
        if self.start_distance_m is None and distance_m == distance_m:  # not NaN
            self.start_distance_m = distance_m
        self._refresh()

    def update_mode(self, robot: str, mode: str) -> None:
        self.modes[robot] = mode
        self._refresh()

    def _refresh(self) -> None:
        if self._live is not None:
            self._live.update(self._render())

    def _render(self) -> Table:
        """One line: how far the box has come (a bar), the time used of the limit, the
        deviation and each robot's mode."""
        table = Table.grid(padding=(0, 2))
        modes = "  ".join(f"{robot}: [bold]{mode}[/]" for robot, mode in sorted(self.modes.items()))
        start = self.start_distance_m
        done = 0.0 if not start else min(max(1.0 - self.distance_m / start, 0.0), 1.0)
        of_limit = f" / {self.limit_s:.0f}" if self.limit_s else ""
        table.add_row(
            f"[cyan]{self.scenario}[/]",
            ProgressBar(total=1.0, completed=done, width=20),
            f"to go {self.distance_m:5.2f} m",
            f"t = {self.sim_time_s:5.1f}{of_limit} s",
            f"dev {self.deviation_m * 1000:5.1f} mm",
            modes,
        )
        return table

    @staticmethod
    def print_summary(report: RunReport, *, json_on_stdout: bool = False) -> None:
        """The run's summary for a person: on stderr when stdout carries the JSON report."""
        human_console(json_on_stdout=json_on_stdout).print(summary(report))
