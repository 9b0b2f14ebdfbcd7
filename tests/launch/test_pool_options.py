"""Where a campaign's runs go: --jobs and --ray, and the one line when --ray cannot be had."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from pushwatch.launch.workers import add_pool_arguments

# `pushwatch sweep` in an interpreter where `import ray` fails, as on a base install.
WITHOUT_RAY = (
    "import sys; sys.modules['ray'] = None\n"
    "from pushwatch.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_pool_arguments(parser)
    return parser.parse_args(argv)


def test_jobs_says_whether_it_was_given_so_a_cluster_can_size_itself() -> None:
    assert parse().jobs_given is False and parse().jobs >= 1
    given = parse("--jobs", "3", "--ray", "auto")
    assert (given.jobs, given.jobs_given, given.ray) == (3, True, "auto")
    assert parse().ray is None


def sweep(*argv: str, script: str | None = None) -> subprocess.CompletedProcess[str]:
    start = [sys.executable, "-c", script] if script else [sys.executable, "-m", "pushwatch"]
    return subprocess.run(
        [*start, "sweep", *argv], capture_output=True, text=True, timeout=120,
        stdin=subprocess.DEVNULL,
    )  # fmt: skip


def test_ray_not_installed_is_one_line_and_exit_2(tmp_path: Path) -> None:
    done = sweep("paper_static", "--ray", "auto", "--out", str(tmp_path / "o"), script=WITHOUT_RAY)
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        "pushwatch sweep: --ray needs Ray, which is not installed: pip install 'pushwatch[cluster]'"
    ]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["--ray", "head:port"], "pushwatch sweep: --ray head:port: expected auto, HOST:PORT"),
        (["--ray", "auto", "--placement", "processes"], "pushwatch sweep: --ray runs composed"),
    ],
)
def test_a_ray_option_that_cannot_work_is_one_line_and_exit_2(
    tmp_path: Path, argv: list[str], line: str
) -> None:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'pushwatch[cluster]')")
    done = sweep("paper_static", *argv, "--out", str(tmp_path / "o"))
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.splitlines()) == 1 and done.stderr.startswith(line), done.stderr
    assert not (tmp_path / "o").exists()
