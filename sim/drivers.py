"""The robots' motor drivers: which wheel command drives a robot at a tick.

A real differential-drive driver runs on the last command it received until that is older
than its command timeout, then stops the motors (ROS's diff_drive_controller: cmd_vel_timeout,
0.5 s by default) — one lost command does not stop a robot, a silent controller does. Every
clock applies this rule (pushwatch/nodes/sim_clock.py), and so does `pushwatch resim`.

Why it matters (issue 13): a lockstep simulator that stopped a robot at *every* lost command
made command loss a push on the formation — one pusher held still for 0.1 s while the other
pushed yaws the box (at 28 % loss, a stop every 3.5 ticks per robot) — and on the hunt's
world 253 (an obstacle dead ahead) that put the box on the obstacle.
"""

from __future__ import annotations

from typing import Final

COMMAND_TIMEOUT_S: Final = 0.5  # a robot whose newest command is older than this is stopped


def command_timeout_ticks(control_period_ns: int) -> int:
    """COMMAND_TIMEOUT_S in control ticks (at least one)."""
    return max(1, round(COMMAND_TIMEOUT_S * 1e9 / control_period_ns))


def command_drives(command_tick: int, tick: int, timeout_ticks: int) -> bool:
    """Whether the command of ``command_tick`` still drives the robot at ``tick``: it is not
    from the future and at most ``timeout_ticks`` old."""
    return 0 <= tick - command_tick <= timeout_ticks
