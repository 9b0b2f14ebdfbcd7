"""What the world does that no agent commands: the floor's friction by place, the box's drawn
parameters, external pushes and wheel noise. Pure Python (no pymunk): sim/world.py applies them.

Every draw comes from a stream of its own, seeded from the run's seed and a name (as the sensor
noise in sim/sensors.py), so which disturbances a scenario has never shifts another's draws,
and the same scenario + seed gives the same draws in every process and placement.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from typing import NamedTuple

from bus_schemas.scenario import BoxSpec, FloorRegion, Push, Scenario, WheelNoise

SCENARIO_SOURCE = "scenario"  # the source of a push the scenario itself holds


def stream(seed: int, *names: str) -> random.Random:
    """An independent random stream for ``names`` in the run of ``seed``.

    A str seed is hashed with SHA-512 by random.seed (version 2): the same in every process and
    independent of PYTHONHASHSEED.
    """
    return random.Random("/".join(("pushwatch", str(seed), *names)))


# ---------------------------------------------------------------------- the box


class BoxDraw(NamedTuple):
    """The box of this run: its mass, floor friction and centre of mass (box frame)."""

    mass_kg: float
    ground_mu: float
    com_x_m: float
    com_y_m: float


def draw_box(box: BoxSpec, scenario: Scenario, seed: int) -> BoxDraw:
    """The box's parameters for the run: each drawn range uniformly, the others as given.

    Four uniforms are drawn in a fixed order whatever is set, so giving one range never
    changes another's draw.
    """
    draws = scenario.disturbances.box
    rng = stream(seed, "box")
    u = [rng.random() for _ in range(4)]

    def pick(bounds: tuple[float, float] | None, nominal: float, k: int) -> float:
        if bounds is None:
            return nominal
        low, high = bounds
        return low + (high - low) * u[k]

    return BoxDraw(
        mass_kg=pick(draws.mass_kg, box.mass_kg, 0),
        ground_mu=pick(draws.ground_mu, box.ground_mu, 1),
        com_x_m=pick(draws.com_x_m, 0.0, 2),
        com_y_m=pick(draws.com_y_m, 0.0, 3),
    )


def support_weights(
    points: Sequence[tuple[float, float]], com_x_m: float, com_y_m: float
) -> list[float]:
    """The share of the box's weight each support point carries (they sum to 1).

    A rigid box on a flat floor presses on it linearly across the footprint, p = a + b·x + c·y,
    with the resultant through the centre of mass: for points symmetric about the centre,
    wᵢ = (1 + cx·xᵢ/⟨x²⟩ + cy·yᵢ/⟨y²⟩) / n. A negative share (a centre of mass outside the
    middle of the footprint, which the scenario checks refuse) is cut to 0 and the rest scaled.
    """
    n = len(points)
    mean_x2 = sum(x * x for x, _ in points) / n
    mean_y2 = sum(y * y for _, y in points) / n
    raw = [
        max(
            0.0,
            1.0
            + (com_x_m * x / mean_x2 if mean_x2 > 0 else 0.0)
            + (com_y_m * y / mean_y2 if mean_y2 > 0 else 0.0),
        )
        for x, y in points
    ]
    total = sum(raw)
    return [w / total for w in raw]


# ---------------------------------------------------------------------- the floor


class _Region(NamedTuple):
    number: int  # its place in the scenario's list
    ground_mu: float | None
    traction_mu: float | None
    # Axis-aligned bounds, for cheap rejection.
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    disc: tuple[float, float, float] | None  # (x, y, r²)
    edges: tuple[tuple[float, float, float, float], ...]  # (ax, ay, bx - ax, by - ay), CCW


def _compile(index: int, spec: FloorRegion) -> _Region:
    if spec.is_disc:
        r = spec.radius_m
        x, y = spec.x_m, spec.y_m
        return _Region(
            index, spec.ground_mu, spec.traction_mu, x - r, x + r, y - r, y + r, (x, y, r * r), ()
        )
    vertices = spec.polygon()
    twice_area = sum(
        ax * by - bx * ay
        for (ax, ay), (bx, by) in zip(vertices, vertices[1:] + vertices[:1], strict=True)
    )
    if twice_area < 0:  # make them counter-clockwise: inside is left of every edge
        vertices = vertices[::-1]
    edges = tuple(
        (ax, ay, bx - ax, by - ay)
        for (ax, ay), (bx, by) in zip(vertices, vertices[1:] + vertices[:1], strict=True)
    )
    xs, ys = [x for x, _ in vertices], [y for _, y in vertices]
    return _Region(
        index, spec.ground_mu, spec.traction_mu, min(xs), max(xs), min(ys), max(ys), None, edges
    )


def _contains(region: _Region, x: float, y: float) -> bool:
    if not (region.x_min <= x <= region.x_max and region.y_min <= y <= region.y_max):
        return False
    if region.disc is not None:
        cx, cy, r2 = region.disc
        return (x - cx) ** 2 + (y - cy) ** 2 <= r2
    return all(ex * (y - ay) - ey * (x - ax) >= 0.0 for ax, ay, ex, ey in region.edges)


Candidates = tuple[_Region, ...]


def region_among(candidates: Candidates, x_m: float, y_m: float) -> int:
    """The first (topmost) of ``candidates`` that contains (x, y), or -1 for the plain floor."""
    for region in candidates:
        if _contains(region, x_m, y_m):
            return region.number
    return -1


class FloorMap:
    """The floor's friction by place: which region a point is on, and its coefficients.

    Regions are searched from the last to the first, so a later region in the file lies on
    top of an earlier one.
    """

    def __init__(self, regions: Sequence[FloorRegion]) -> None:
        self._regions = tuple(_compile(i, r) for i, r in enumerate(regions))
        self._ground = tuple(r.ground_mu for r in self._regions)
        self._traction = tuple(r.traction_mu for r in self._regions)

    def __bool__(self) -> bool:
        return bool(self._regions)

    def region_at(self, x_m: float, y_m: float, *, ground: bool) -> int:
        """The index of the topmost region at (x, y) that sets the box's (``ground``) or the
        wheels' coefficient, or -1 for the plain floor."""
        return region_among(self.near(x_m, y_m, 0.0, ground=ground), x_m, y_m)

    def near(self, x_m: float, y_m: float, radius_m: float, *, ground: bool) -> Candidates:
        """The regions, topmost first, that set the box's (``ground``) or the wheels'
        coefficient and whose bounds come within ``radius_m`` of (x, y): the only ones a
        point of a body inside that circle can be on (a broad phase, once per tick)."""
        values = self._ground if ground else self._traction
        return tuple(
            r
            for r in reversed(self._regions)
            if values[r.number] is not None
            and r.x_min - radius_m <= x_m <= r.x_max + radius_m
            and r.y_min - radius_m <= y_m <= r.y_max + radius_m
        )

    def ground_mu(self, index: int, plain: float) -> float:
        value = self._ground[index] if index >= 0 else None
        return plain if value is None else value

    def traction_mu(self, index: int, plain: float) -> float:
        value = self._traction[index] if index >= 0 else None
        return plain if value is None else value


# ---------------------------------------------------------------------- pushes


class ScheduledPush(NamedTuple):
    """A push and the control tick it begins at."""

    tick: int
    order: int  # the scenario's pushes first, then the fault plan's, each in file order
    source: str  # "scenario" or the fault rule's name
    push: Push


def start_tick(at_s: float, control_period_ns: int) -> int:
    """The first control tick whose time is ``at_s`` or later (as process faults are timed)."""
    tick = max(0, math.ceil(at_s * 1e9 / control_period_ns))
    while tick > 0 and at_s <= (tick - 1) * control_period_ns / 1e9:
        tick -= 1
    while at_s > tick * control_period_ns / 1e9:
        tick += 1
    return tick


def push_schedule(
    scenario: Scenario,
    extra: Sequence[tuple[str, Push]],
    control_period_ns: int,
) -> list[ScheduledPush]:
    """Every push of the run, by start tick (then scenario before plan, file order)."""
    named = [(SCENARIO_SOURCE, p) for p in scenario.disturbances.push] + list(extra)
    scheduled = [
        ScheduledPush(start_tick(push.at_s, control_period_ns), order, source, push)
        for order, (source, push) in enumerate(named)
    ]
    return sorted(scheduled, key=lambda s: (s.tick, s.order))


# ---------------------------------------------------------------------- the wheels


class WheelSlip:
    """One robot's wheels: the per-run scale of each and a noise stream per tick."""

    __slots__ = ("_noise", "_sigma", "scale_l", "scale_r")

    def __init__(self, spec: WheelNoise, seed: int, robot: str) -> None:
        rng = stream(seed, robot, "wheel_scale")
        self.scale_l = 1.0 + _clipped_gauss(rng, spec.scale_sigma)
        self.scale_r = 1.0 + _clipped_gauss(rng, spec.scale_sigma)
        self._sigma = spec.noise_sigma
        self._noise = stream(seed, robot, "wheel_noise")

    def scales(self) -> tuple[float, float]:
        return self.scale_l, self.scale_r

    def factors(self) -> tuple[float, float]:
        """This tick's factors of the left and right wheel: scale · (1 + noise).

        Drawn once per control tick whatever the wheels were told (stopped, lost command), so
        that the stream's position depends on the tick alone.
        """
        if self._sigma <= 0.0:
            return self.scale_l, self.scale_r
        n_l = _clipped_gauss(self._noise, self._sigma)
        n_r = _clipped_gauss(self._noise, self._sigma)
        return self.scale_l * (1.0 + n_l), self.scale_r * (1.0 + n_r)


def _clipped_gauss(rng: random.Random, sigma: float) -> float:
    """N(0, σ) clipped at ±3σ; 0 without drawing when σ = 0."""
    if sigma <= 0.0:
        return 0.0
    return min(max(rng.gauss(0.0, sigma), -3.0 * sigma), 3.0 * sigma)
