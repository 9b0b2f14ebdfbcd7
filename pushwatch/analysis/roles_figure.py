"""``roles.png``: who held which role over time, with the auctions and the awards (issue 14).

One row per role (the pushers, then the watcher), a bar per tenure in its holder's colour and
named inside; each auction a dotted line on its role's row from its announcement to its close,
each award a triangle with what it granted ("no bidder" if nothing). From the recorded role
messages alone (roles.py); a recording without any says so on the figure.
"""

from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.patches import Patch

from bus_schemas.roles import WATCHER_ROLE, pusher_index
from pushwatch.analysis import style
from pushwatch.analysis.metrics import Metrics
from pushwatch.analysis.roles import RolesTimeline, roles_timeline
from pushwatch.analysis.timeline import Timeline

TIME_LABEL = "simulation time [s]"


def timeline_roles(timeline: Timeline) -> RolesTimeline:
    """The roles timeline of a loaded recording (its control rate, 10 Hz if unknown)."""
    hz = 1e9 / timeline.control_period_ns if timeline.control_period_ns > 0 else 10.0
    return roles_timeline(timeline.role_messages, hz)


def _role_order(roles: RolesTimeline) -> list[str]:
    names = {t.role for t in roles.tenures}
    names |= {r for a in roles.auctions for r in a.roles}
    names |= {r for w in roles.awards for r, _ in w.grants}
    pushers = sorted(
        (r for r in names if pusher_index(r) is not None), key=lambda r: pusher_index(r) or 0
    )
    return (
        pushers
        + sorted(r for r in names if r not in pushers and r != WATCHER_ROLE)
        + ([WATCHER_ROLE] if WATCHER_ROLE in names else [])
    )


def role_rows(timeline: Timeline) -> int:
    """How many rows the figure has (at least one)."""
    return max(len(_role_order(timeline_roles(timeline))), 1)


def plot_roles(timeline: Timeline, metrics: Metrics, figure: Figure) -> Figure:
    """Draw the roles over time on ``figure`` (the caller makes it: figures.py's size and DPI)."""
    roles = timeline_roles(timeline)
    order = _role_order(roles)
    ax = figure.add_subplot()
    start, end = float(timeline.truth.t_s[0]), timeline.end_s
    if not order:
        ax.text(0.5, 0.5, "no role messages in the recording", ha="center", va="center",
                transform=ax.transAxes)  # fmt: skip
        ax.set_axis_off()
        return figure
    row = {role: i for i, role in enumerate(order)}
    holders = sorted({t.robot for t in roles.tenures}, key=lambda r: (r not in timeline.robots, r))
    for t in roles.tenures:
        s, e = roles.s(t.from_tick), roles.s(t.to_tick + 1)
        colour = style.robot_colour(t.robot, timeline.robots)
        ax.broken_barh([(s, max(e - s, 1e-3))], (row[t.role] - 0.35, 0.7), facecolors=colour,
                       edgecolor="white", lw=0.5)  # fmt: skip
        if (e - s) / max(end - start, 1e-9) > 0.06:
            ax.text((s + e) / 2, row[t.role], t.robot, ha="center", va="center", fontsize=8)
    for a in roles.auctions:
        for role in a.roles:
            y = row[role] + 0.42
            ax.plot([roles.s(a.tick), roles.s(a.close_tick)], [y, y], ":", color="black", lw=1.2)
    for w in roles.awards:
        granted = dict(w.grants)
        for a in (
            x for x in roles.auctions if (x.tick, x.announcer) == (w.auction_tick, w.announcer)
        ):
            for role in a.roles:
                x, y = roles.s(w.tick), row[role] - 0.42
                ax.plot([x], [y], marker="v", color="black", ms=6)
                text = f"→ {granted[role]}" if role in granted else "no bidder"
                ax.annotate(text, (x, y), xytext=(3, 4), textcoords="offset points", fontsize=7)
    style.mark_events(ax, timeline, label=True, text=False)
    ax.set_yticks(range(len(order)), order)
    ax.set_ylim(len(order) - 0.5, -0.7)
    ax.set_xlim(start, end)
    ax.set_xlabel(TIME_LABEL)
    ax.grid(True, axis="x", color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    handles = [Patch(facecolor=style.robot_colour(r, timeline.robots), label=r) for r in holders]
    extra, _ = ax.get_legend_handles_labels()
    ax.legend(handles=handles + extra, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
              title="holder")  # fmt: skip
    done = len(roles.hand_overs)
    ax.set_title(
        f"Roles over time: {done} hand-over{'s' if done != 1 else ''} (dotted: auction, ▼: award)"
    )
    return figure


__all__ = ["plot_roles", "role_rows", "timeline_roles"]
