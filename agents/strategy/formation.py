"""The pushers' shared decision: Eqs. (10), (11), (14), (15) and the avoidance manoeuvre.

Both pushers run :func:`formation_step` on the same inputs (both pushers' poses of one tick and
one perception message) and therefore reach the same mode independently: the function is
deterministic in its inputs (no clock, no randomness, sets are only iterated in sorted order,
float reductions run over sorted sequences).

Frames: everything is decided in the *virtual robot's* frame (midpoint of the pushers, heading
the circular mean of theirs), x ahead, y left.

The manoeuvre, one obstacle cluster at a time:

1. **Detect** (Eq. (10)): a cluster is in the way if one of its points is ahead (x > 0), nearer
   than the destination, within the look-ahead, and η = |y| − (W_box/2 + η_margin) ≤ 0.
   *Choice:* the printed η subtracts half the pusher spacing (0.6 m), but the box is 0.8 m
   half-wide, so a point at |y| = 0.7 would pass the printed test and hit the box; the box
   half-width plus a margin is what must stay clear (:func:`eq10_eta`; the printed form is
   :func:`eq10_eta_paper`, tested side by side).
   *Choice:* the look-ahead is ρ_max + sweep margin (about 4.2 m). Deciding later than that
   would be too late to turn (see 3.); deciding earlier commits the formation to a straight
   approach while it may still be turning towards the destination, and decides the side on a
   partly mapped obstacle.
2. **Side** (Eq. (11)): the slopes from both pushers to the obstacle point, computed once at
   detection *in the virtual frame*. *Choice:* in the world frame, as printed, the slopes mean
   something else for every heading (tested: with the formation heading +y the printed reading
   turns into the obstacle). For a cluster the point used is the middle of the cluster's
   lateral extent ahead (at the nearest point's x): for one point this is Eq. (11) exactly;
   for an extended obstacle it picks the side with the shorter way round (the wall scenario).
3. **Turn start**: *choice (notes/strategy.md §3):* the paper starts when the farther pusher is
   r_f + d_safe from the point, which only suits a pivot turn. With a common-centre turn of
   radius R about centre C, the box's far front corner sweeps radius ρ_max = √(x_f² + (R +
   W/2)²) about C. The formation goes straight while every point of the cluster is farther than
   ρ_max + sweep margin from where C would be, and starts the turn at the first tick that is no
   longer true: then the whole turn, of any angle, stays clear of every stored point, and the
   detour is the smallest that guarantees it. If the turn is already due at detection (an
   obstacle seen late), the side whose sweep is clear for the angle needed is preferred.
4. **Turn end** (Eq. (14)): k_o2 = k_o3 = ±∞, i.e. the first point q_o is abeam (x ≤ 0 in the
   virtual frame); *and*, for extended obstacles, no point of the cluster is in the corridor.
5. **Pass**: *choice:* the paper's "…or the virtual robot passes the first point" ends the pass
   at once (q_o is abeam already). Instead: forward until every point of the cluster is behind
   the pusher line by the pass margin; then the cluster's points are marked handled, so η does
   not fire on them again while the formation turns back (Eq. (15)).
   *Which pusher is 'first':* the paper ends the pass when 'the first turning robot q2' has
   passed the obstacle; in its Fig. 2 (TurnR) q2 is the outer pusher, the one nearer the
   obstacle, and the paper never says which one it is for TurnL. Testing the pusher *line* (the
   virtual frame's x) makes the rule the same for both turn directions and both pushers.

Beyond the paper (issue 12; tests/strategy/test_replan.py):

* **A clear corridor first** (:func:`plan_turn`): at detection, for both sides, the smallest turn
  after which Eq. (10)'s corridor is clear of *every* mapped point with the turn's sweep the η
  margin clear all the way. If one exists, the smaller (Eq. (11)'s side on ties) is taken at
  once, and the turn ends as soon as the corridor is clear (not at Eq. (14)'s abeam): a gap
  wider than box + margins is driven through, and a single obstacle is passed with the least
  heading change. Without one, the paper's manoeuvre as above (approach, Eq. (11), Eq. (14)).
* **Turn guard**: an avoidance turn whose next steps would bring a mapped point nearer the box
  than η margin − 2 cm stops turning: straight on if the corridor is clear, else the other side
  once, else STALLED.
* **No mode without progress** (:class:`WatchLimits`): each leg (tracking, approach, turn, pass)
  has a cost it must lower by PROGRESS_STEP_M within a bound derived from the slowest speed the
  mode legitimately drives (3.1 s; tracking 62 s, half a turn); an avoidance turn also may not
  rotate more than π. On expiry a turn tries the other side once, anything else stops for good
  (STALLED, with ``stall_reason``). Counted in steps; halted steps (STOP) do not count.

Tracking (Eq. (15)) is ±δ on y_vir,D, with two additions: *hysteresis* (a tracking turn runs
until |y| ≤ δ/2, not δ, so that a target drifting sideways does not flip Forward/Turn every tick;
the band δ/2 still covers the overshoot of one-tick-late turning at 15 m), and *destination
behind* (x < 0: keep turning to one side, a turn of more than 90° with forward-only wheels; the
side is that of y, or the current turn's, so that it never flips midway). A tracking turn whose
sweep would touch a mapped point is postponed (go straight) until it is clear.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from agents.strategy.clusters import Cluster
from agents.strategy.coverage import Corridor, CoverageView, first_unscanned, unscanned_near
from agents.strategy.geometry import (
    Frame,
    Point,
    Pose,
    centroid_robot,
    distance,
    left_normal,
    to_local,
    to_world,
    virtual_robot,
)
from agents.strategy.mapping import PerceptionView
from agents.strategy.modes import Event, Mode, next_mode
from agents.strategy.point_index import PointIndex, index_points, near
from agents.strategy.wheels import Turn, tracking_turn_radius_m, turn_radius_about_virtual_m
from bus_schemas.geometry import wrap_angle
from bus_schemas.scenario import BoxSpec, RobotParams, StrategyParams

# Defaults for parameters StrategyParams does not (yet) carry.
DONE_DISTANCE_M = 0.5  # box estimate this close to the destination: stop pushing (sim ends at 1 m)
DONE_HYSTERESIS_M = 0.3  # leave DONE only if the destination got this much farther
EQ15_EXIT_FRACTION = 0.5  # a tracking turn ends at |y_vir,D| ≤ this · δ (hysteresis)
EQ15_REVERSAL_SIGMAS = 4.0  # a reversal clears δ + this many heading σ × distance (hysteresis)
LEAD_TIME_MAX_S = 30.0  # aim at the moving destination's position this far ahead at most
TRACK_SWEEP_CHECK = True  # postpone a tracking turn whose sweep would touch a mapped point
CLEARANCE_TOLERANCE_M = 0.02  # the box may come this much nearer than η margin (issue 12)
TURN_GUARD_STEPS = 2  # an avoidance turn stops when its sweep is this many steps from a point
SHAPE_FILTER_ALPHA = 0.15  # smoothing of the pair's shape estimate (time constant ≈ 6 ticks)

AVOID_TURNS = (Mode.AVOID_TURN_L, Mode.AVOID_TURN_R)
TRACKING = (Mode.TRACK_FORWARD, Mode.TRACK_TURN_L, Mode.TRACK_TURN_R)
MOVING = (*TRACKING, Mode.AVOID_APPROACH, *AVOID_TURNS, Mode.AVOID_PASS)
STARTS = (Event.START_TURN_L, Event.START_TURN_R)
HOLDS = (Mode.STOP, Mode.WAIT_SCAN)  # stand still, and resume where they began (PREVIOUS)
# The longest the formation waits for the watcher to scan the ground ahead before it stops for
# good (STALLED, saying where): a watcher on the far side of a 12 m wall, at 0.3 m/s on a
# detour twice the wall's length, needs 80 s.
SCAN_WAIT_MAX_S = 90.0


# ---------------------------------------------------------------------- state


@dataclass(frozen=True, slots=True)
class Avoidance:
    """The obstacle being avoided, stored at detection (world frame)."""

    turn: Turn  # Eq. (11), decided once (or turned round once by the watchdog)
    anchor: Point  # q_o: the cluster's nearest point in the corridor at detection
    cluster: frozenset[Point]  # the cluster's points known so far (grows as the map grows)
    replanned: bool = False  # the watchdog has turned this avoidance round already
    # A clear corridor was found at detection within a turn of this side (plan_turn): the turn
    # then ends as soon as the corridor ahead is clear (the tight detour, or a gap passed).
    slip: bool = False
    # A slip turn that corrects a pass whose corridor closed (the map crept by more than the
    # allowance): it ends as soon as the plain corridor (no allowance) is clear.
    correction: bool = False
    plan_rad: float = 0.0  # a slip's planned turn (plan_turn): whose corridor must be known


@dataclass(frozen=True, slots=True)
class Progress:
    """The progress watchdog's memory of the current leg (see "No mode without progress")."""

    leg: str  # "track", or the avoidance mode's value
    best_m: float  # the leg's cost at its last progress mark (smaller is better)
    stalled_steps: int  # steps since that mark
    turned_rad: float  # rotation in the avoidance turn's direction since the leg began
    heading_rad: float  # the virtual robot's heading at the last step


@dataclass(frozen=True, slots=True)
class ShapeEstimate:
    """The pair's shape, low-pass filtered over ticks (for the pushers' formation feedback).

    Pose readings carry white noise (1 cm, 0.3° in noisy_static); the shape errors the feedback
    corrects grow over seconds. Filtering here, in the state both pushers compute identically
    from the same two poses, keeps the feedback from chasing noise (tested in closed loop:
    unfiltered, 1 cm of pose noise quadrupled the deviation in the 200° turn of target_behind).
    """

    ahead_m: float  # left pusher minus right pusher, along the virtual heading
    heading_diff_rad: float  # left heading minus right heading
    spacing_m: float  # distance between the pushers


@dataclass(frozen=True, slots=True)
class FormationState:
    mode: Mode
    previous: Mode  # the last mode other than STOP and WAIT_SCAN: where those resume
    spacing_m: float  # the pushers' nominal centre distance D, from the start postures
    avoidance: Avoidance | None = None
    handled: frozenset[Point] = frozenset()  # obstacle points already passed
    shape: ShapeEstimate | None = None  # None until the first step
    progress: Progress | None = None  # the watchdog's view of the current leg
    stall_reason: str = ""  # why the watchdog stopped the formation (mode STALLED)
    # The side of the last tracking turn, kept through TRACK_FORWARD (and STOP): Eq. (15)'s
    # reversal hysteresis (eq15_reversal_band_m). None once the formation left tracking.
    last_track_turn: Turn | None = None
    # Derived from the last perception's points and ``handled``, kept for the next step (most
    # steps see the same points): a cache, so not part of the state's value.
    index: PointIndex | None = field(default=None, repr=False, compare=False)
    # WAIT_SCAN (issue 12): the unscanned point of the corridor ahead it waits for, and for
    # how many steps in a row it has waited (bounded by SCAN_WAIT_MAX_S).
    unscanned: Point | None = None
    scan_wait_steps: int = 0


def formation_centre(left: Pose, right: Pose, between: Sequence[Pose] = ()) -> Pose:
    """The virtual robot: the pushers' centroid (k = 2: the paper's midpoint, bit for bit)."""
    if not between:
        return virtual_robot(left, right)
    return centroid_robot((left, *between, right))


def measure_shape(left: Pose, right: Pose) -> ShapeEstimate:
    """The pair's shape from one pair of poses."""
    vir = virtual_robot(left, right)
    q2 = to_local(vir, Point(x_m=left.x_m, y_m=left.y_m))
    return _shape(left, right, q2, to_local(vir, Point(x_m=right.x_m, y_m=right.y_m)))


def _shape(left: Pose, right: Pose, q2: Point, q3: Point) -> ShapeEstimate:
    """measure_shape, given the pushers in the virtual frame (a step has them already)."""
    return ShapeEstimate(
        q2.x_m - q3.x_m, wrap_angle(left.theta_rad - right.theta_rad), distance(left, right)
    )


def filter_shape(previous: ShapeEstimate | None, measured: ShapeEstimate) -> ShapeEstimate:
    """Exponential smoothing with SHAPE_FILTER_ALPHA (the first measurement is taken as is)."""
    if previous is None:
        return measured
    a = SHAPE_FILTER_ALPHA
    return ShapeEstimate(
        previous.ahead_m + a * (measured.ahead_m - previous.ahead_m),
        previous.heading_diff_rad
        + a * wrap_angle(measured.heading_diff_rad - previous.heading_diff_rad),
        previous.spacing_m + a * (measured.spacing_m - previous.spacing_m),
    )


def initial_formation_state(left: Pose, right: Pose) -> FormationState:
    """Stopped until the first usable perception arrives; then Eq. (15) tracking.

    The start postures fix the formation tuple (Problem 1): D is their distance."""
    return FormationState(Mode.STOP, Mode.TRACK_FORWARD, distance(left, right))


# ---------------------------------------------------------------------- geometry


@dataclass(frozen=True, slots=True)
class Footprint:
    """The formation (box + pushers) in the virtual frame: a rectangle."""

    x_rear_m: float  # the pushers' backs
    x_front_m: float  # the box's front edge
    half_width_m: float  # the box's half-width (the pushers are inside it laterally)


def formation_footprint(robot: RobotParams, box: BoxSpec, spacing_m: float) -> Footprint:
    """The pushers touch the box's rear edge, so it is at x = r_robot and its front at
    r_robot + depth (0.95 m): the 'x_f = 0.8 + r_robot' of notes/strategy.md §3."""
    return Footprint(
        -robot.radius_m,
        robot.radius_m + box.depth_m,
        max(box.width_m / 2.0, spacing_m / 2.0 + robot.radius_m),
    )


def turn_centre(vir: Pose, turn: Turn, radius_m: float) -> Point:
    n = left_normal(vir.theta_rad)
    s = int(turn)
    return Point(x_m=vir.x_m + s * radius_m * n.x_m, y_m=vir.y_m + s * radius_m * n.y_m)


def swept_radius_m(radius_m: float, fp: Footprint) -> float:
    """ρ_max: the radius the box's far front corner sweeps about the turning centre."""
    return math.hypot(max(fp.x_front_m, -fp.x_rear_m), radius_m + fp.half_width_m)


def turn_due(
    points: frozenset[Point] | tuple[Point, ...],
    vir: Pose,
    turn: Turn,
    radius_m: float,
    fp: Footprint,
    sweep_margin_m: float,
) -> bool:
    """True once some point is within ρ_max + margin of the turning centre (notes §3)."""
    c = turn_centre(vir, turn, radius_m)
    limit = swept_radius_m(radius_m, fp) + sweep_margin_m
    return any(distance(p, c) <= limit for p in points)


def turn_clear_angle(
    points_vir: tuple[Point, ...], turn: Turn, radius_m: float, fp: Footprint, margin_m: float
) -> float:
    """The rotation [rad, ≥ 0] about the turning centre after which the footprint, grown by
    ``margin_m``, first touches one of the points (virtual frame); inf if never within a turn.

    For TurnL the centre is C = (0, R). A point at polar angle ψ about C is hit when the
    footprint's leading edge at that radius, ψ_hi(ρ), has rotated onto it: α = ψ − ψ_hi
    (mod 2π). TurnR is the mirror image (y → −y).
    """
    a, b, h, rho_max = _sweep_bounds(radius_m, fp, margin_m)
    r = radius_m
    # Loop invariants, computed once (the same values as inline).
    inner = r - h
    inner_sq = inner**2
    rho_near = math.hypot(b, inner)  # the near front corner's radius
    full_turn = 2.0 * math.pi
    best = math.inf
    s = int(turn)
    for p in points_vir:
        x, y = p.x_m, s * p.y_m
        if a <= x <= b and -h <= y <= h:
            return 0.0
        u, w = x, y - r
        rho = math.hypot(u, w)
        if rho > rho_max:
            continue
        if h >= r:
            # The centre is inside the footprint's lateral extent (a pivot): every radius up to
            # ρ_max is swept; be conservative.
            return 0.0
        if rho < inner:
            continue
        if rho <= rho_near:
            psi_hi = math.atan2(h - r, math.sqrt(max(rho * rho - inner_sq, 0.0)))
        else:
            psi_hi = math.atan2(-math.sqrt(max(rho * rho - b * b, 0.0)), b)
        alpha = (math.atan2(w, u) - psi_hi) % full_turn
        if alpha < best:
            best = alpha
    return best


def _sweep_bounds(
    radius_m: float, fp: Footprint, margin_m: float
) -> tuple[float, float, float, float]:
    """The grown footprint's rear x, front x and half-width, and ρ_max about the centre."""
    a = fp.x_rear_m - margin_m
    b = fp.x_front_m + margin_m
    h = fp.half_width_m + margin_m
    return a, b, h, math.hypot(max(-a, b), radius_m + h)


def needed_turn_angle(anchor_vir: Point, turn: Turn, radius_m: float) -> float:
    """The rotation about the turning centre that brings a point ahead abeam (x = 0)."""
    u, w = anchor_vir.x_m, int(turn) * anchor_vir.y_m - radius_m
    return max(math.atan2(w, u) + math.pi / 2.0, 0.0)


# ---------------------------------------------------------------------- the equations


def eq10_eta_paper(dist_m: float, phi_vir_o_rad: float, q2: Pose, q3: Pose) -> float:
    """Eq. (10) as printed: dist·|sin φ_vir,o| − ½·|q2 − q3| (half the pusher spacing)."""
    return dist_m * abs(math.sin(phi_vir_o_rad)) - 0.5 * distance(q2, q3)


def eq10_eta(p_vir: Point, box_width_m: float, margin_m: float) -> float:
    """Eq. (10) as used: |y_vir,o| − (W_box/2 + margin). ≤ 0: the point is in the box's way."""
    return abs(p_vir.y_m) - (box_width_m / 2.0 + margin_m)


def eq11_turn(q_o: Point, q2: Point, q3: Point) -> Turn:
    """Eq. (11): TurnR if |k_2,o| ≤ k_3,o, else TurnL, with k_i,o = (y_o − y_i)/(x_o − x_i),
    q2 the left pusher, all in the virtual frame, q_o ahead of both.

    Sign convention: with q2 at +y, |k2| ≤ k3 ⇔ y_o ≥ (y2 + y3)/2 (for pushers abreast), i.e.
    the point is left of the centre line, and the formation turns right, away from it; this
    holds for points outside the pusher span too. A point exactly on the centre line turns
    right (the '≤'). If q_o is not ahead of both pushers the slopes are meaningless; the
    equivalent lateral test is used instead.
    """
    dx2, dx3 = q_o.x_m - q2.x_m, q_o.x_m - q3.x_m
    if dx2 <= 1e-9 or dx3 <= 1e-9:
        return Turn.RIGHT if q_o.y_m >= (q2.y_m + q3.y_m) / 2.0 else Turn.LEFT
    k2 = (q_o.y_m - q2.y_m) / dx2
    k3 = (q_o.y_m - q3.y_m) / dx3
    return Turn.RIGHT if abs(k2) <= k3 else Turn.LEFT


def eq14_turn_end(q_o_vir: Point) -> bool:
    """Eq. (14): k_o2 = k_o3 = ±∞, i.e. the obstacle point is abeam: x ≤ 0 (virtual frame)."""
    return q_o_vir.x_m <= 0.0


def eq15_track(y_vir_d_m: float, delta_m: float) -> Turn | None:
    """Eq. (15): Forward (None) if |y| ≤ δ, TurnR if y < −δ, TurnL if y > δ."""
    if y_vir_d_m < -delta_m:
        return Turn.RIGHT
    if y_vir_d_m > delta_m:
        return Turn.LEFT
    return None


def aim_point(
    destination: Point, vx_mps: float, vy_mps: float, origin: Point, speed_mps: float
) -> Point:
    """Where to head for a destination moving at (vx, vy): its position after the time the
    formation needs to cover the distance at ``speed_mps`` (capped at LEAD_TIME_MAX_S). For a
    static destination this is the destination. *Choice:* the paper tracks the current position
    (a pursuit curve that bends ever more behind a moving truck); leading it is what the
    watcher's velocity estimate is for."""
    if speed_mps <= 0.0:
        return destination
    t = min(distance(origin, destination) / speed_mps, LEAD_TIME_MAX_S)
    return Point(x_m=destination.x_m + vx_mps * t, y_m=destination.y_m + vy_mps * t)


# ---------------------------------------------------------------------- one step


@dataclass(frozen=True, slots=True)
class _Scene:
    """Everything one step derives from its inputs."""

    vir: Pose
    frame: Frame  # the virtual robot's, for local()
    q2: Point  # pushers in the virtual frame
    q3: Point
    destination: Point
    dest_dist_m: float  # virtual robot to destination
    aim_vir: Point  # the aim point in the virtual frame
    points: tuple[Point, ...]  # every mapped point (world)
    index: PointIndex  # the points sorted, and the clusters of those not yet handled
    fp: Footprint
    radius_m: float  # turning centre's distance from the virtual robot (avoidance turns)
    track_radius_m: float  # the same in Eq. (15)'s tracking turns (wheels.tracking_turn_radius_m)
    lookahead_m: float  # η is evaluated this far ahead
    plan_ahead_m: float  # Eq. (10) decides an avoidance this far ahead (see PLAN_AHEAD_M)
    allowance_m: float  # how much nearer the map's edges may still come (map_allowance_m)
    heading_sigma_rad: float  # the pose heading noise (Eq. (15)'s reversal band)
    turn_step_rad: float  # how far a turn rotates the formation in one step
    params: StrategyParams
    box: BoxSpec
    coverage: CoverageView | None = None  # the ground the watcher scanned (None: not said)

    def local(self, p: Point) -> Point:
        return self.frame.local(p)  # to_local(self.vir, p), without its cos/sin per point

    def fires(self, p: Point) -> bool:
        """Eq. (10) for one world point: ahead, nearer than the destination, in the corridor."""
        q = self.local(p)
        if q.x_m <= 0.0:
            return False
        d = math.hypot(q.x_m, q.y_m)
        if d >= self.dest_dist_m or d > self.lookahead_m:
            return False
        return eq10_eta(q, self.box.width_m, self.params.eta_margin_m) <= 0.0

    def plans(self, p: Point) -> bool:
        """Eq. (10) for deciding: :meth:`fires` out to the planning range, with the corridor
        widened by the allowance, so that a passage only just wider than the formation is
        decided on (pass or go round) while both are still possible, not when the map's
        noisy edges creep into the corridor at the last moment."""
        q = self.local(p)
        if q.x_m <= 0.0:
            return False
        d = math.hypot(q.x_m, q.y_m)
        if d >= self.dest_dist_m or d > self.plan_ahead_m:
            return False
        return eq10_eta(q, self.box.width_m, self.params.eta_margin_m) <= self.allowance_m


def _scene(
    state: FormationState,
    left: Pose,
    right: Pose,
    perception: PerceptionView,
    destination: Point,
    params: StrategyParams,
    robot: RobotParams,
    box: BoxSpec,
    dt_s: float,
    allowance_m: float = 0.0,
    heading_sigma_rad: float = 0.0,
    between: Sequence[Pose] = (),
) -> _Scene:
    vir = formation_centre(left, right, between)
    frame = Frame.of(vir)
    fp = formation_footprint(robot, box, state.spacing_m)
    radius = turn_radius_about_virtual_m(params, robot, state.spacing_m)
    cruise = robot.wheel_radius_m * robot.phi_max_radps
    aim = aim_point(
        destination,
        perception.destination_vx_mps,
        perception.destination_vy_mps,
        Point(x_m=vir.x_m, y_m=vir.y_m),
        cruise,
    )
    points = perception.obstacle_points
    link = box.width_m + 2.0 * params.eta_margin_m
    index = state.index
    if index is None or not index.serves(points, state.handled, link):
        index = index_points(points, state.handled, link)
    lookahead = swept_radius_m(radius, fp) + params.sweep_margin_m
    return _Scene(
        vir=vir,
        frame=frame,
        q2=frame.local(Point(x_m=left.x_m, y_m=left.y_m)),
        q3=frame.local(Point(x_m=right.x_m, y_m=right.y_m)),
        destination=destination,
        dest_dist_m=distance(vir, destination),
        aim_vir=frame.local(aim),
        points=points,
        index=index,
        fp=fp,
        radius_m=radius,
        track_radius_m=tracking_turn_radius_m(params, robot, state.spacing_m),
        lookahead_m=lookahead,
        plan_ahead_m=lookahead + PLAN_AHEAD_M,
        allowance_m=allowance_m,
        heading_sigma_rad=heading_sigma_rad,
        turn_step_rad=cruise * dt_s / (radius + state.spacing_m / 2.0 + robot.axle_m / 2.0),
        params=params,
        box=box,
        coverage=perception.coverage,
    )


def _start_avoidance(scene: _Scene, passing: frozenset[Point] = frozenset()) -> Avoidance | None:
    """Eq. (10) over all unhandled clusters: the one with the nearest point in the way.

    Decided with the planning range and allowance (:meth:`_Scene.plans`), except for the
    points of the obstacle being ``passing`` (AVOID_PASS): the way past it was chosen with the
    allowance to spare, so only a point truly in the corridor (:meth:`_Scene.fires`) counts.
    """

    def test(p: Point) -> bool:
        return scene.fires(p) if p in passing else scene.plans(p)

    # Usually nothing is in the way: find that out from the few points near enough to fire,
    # without clustering. Otherwise the full pass below decides (its order breaks ties).
    if not any(test(p) for p in _may_fire(scene)):
        return None
    best: tuple[float, Point, Cluster] | None = None
    for cluster in scene.index.clusters():
        for p in cluster:
            if test(p):
                d = distance(scene.vir, p)
                if best is None or d < best[0]:
                    best = (d, p, cluster)
    if best is None:
        return None
    _, anchor, cluster = best
    ahead = [q for q in (scene.local(p) for p in cluster) if q.x_m > 0.0]
    y_mid = (min(q.y_m for q in ahead) + max(q.y_m for q in ahead)) / 2.0
    representative = Point(x_m=scene.local(anchor).x_m, y_m=y_mid)
    turn = eq11_turn(representative, scene.q2, scene.q3)
    # A point of the obstacle being passed in the corridor: the map crept by more than the
    # allowance while the formation drove the way it chose. The allowance is spent: correct
    # with the smallest turn to a corridor that is clear now (ahead to the turn look-ahead).
    spent = anchor in passing
    planner = replace(scene, allowance_m=0.0, plan_ahead_m=scene.lookahead_m) if spent else scene
    # A correction starts with a point already within η margin of the box (that is why the
    # corridor closed): its sweep need keep only the clearance target, as the turn guard's
    # does, or no turn away from that point would ever be found (gap_noisy + wheel noise).
    sweep = _guard_margin_m(scene.params) if spent else scene.params.eta_margin_m
    plans = {side: plan_turn(planner, side, sweep) for side in (turn, Turn(-int(turn)))}
    found = [(angle, k, side) for k, (side, angle) in enumerate(plans.items()) if angle is not None]
    if found:  # the side that reaches a clear corridor with the smaller turn (Eq. (11)'s on ties)
        angle, _, side = min(found)
        return Avoidance(
            side, anchor, frozenset(cluster), slip=True, correction=spent, plan_rad=angle
        )
    avoidance = Avoidance(turn, anchor, frozenset(cluster))
    margin = scene.params.sweep_margin_m
    if turn_due(avoidance.cluster, scene.vir, turn, scene.radius_m, scene.fp, margin):
        # Already due at detection (seen late): prefer the side whose sweep is clear for the
        # turn it needs, if Eq. (11)'s side is not.
        other = Turn(-int(turn))
        if not _sweep_ok(scene, anchor, turn) and _sweep_ok(scene, anchor, other):
            avoidance = Avoidance(other, anchor, avoidance.cluster)
    return avoidance


PLAN_AHEAD_M = 1.0  # Eq. (10) decides this much farther ahead than the turn start look-ahead
PLAN_STEP_RAD = math.radians(1.0)  # the resolution of plan_turn's search
PLAN_MAX_RAD = math.pi / 2.0  # a clear corridor farther round than this is no slip


def plan_turn(scene: _Scene, turn: Turn, sweep_margin_m: float | None = None) -> float | None:
    """The smallest rotation (multiple of PLAN_STEP_RAD, up to PLAN_MAX_RAD) of this turn after
    which Eq. (10)'s corridor is clear of every mapped point, with the turn's sweep
    ``sweep_margin_m`` (default: the η margin) clear of them all the way; None if there is none.

    Rotating the formation by α about the turning centre C (virtual frame) shows a fixed point
    q at Rot(−s·α)(q − C) + C, s = ±1 the turn's sign."""
    margin = scene.params.eta_margin_m
    sweep = margin if sweep_margin_m is None else sweep_margin_m
    clear = turn_clear_angle(
        _sweep_points(scene, turn, sweep), turn, scene.radius_m, scene.fp, sweep
    )
    # The corridor must be clear with the allowance to spare, out to the planning range: the
    # map's edges may still come nearer by the allowance while the formation drives through.
    half = scene.box.width_m / 2.0 + margin + scene.allowance_m
    rear = scene.fp.x_rear_m - margin
    ahead = scene.plan_ahead_m
    reach = scene.radius_m + math.hypot(max(ahead, -rear), half)
    pts = [scene.local(p) for p in near(scene.index.by_x, scene.vir, reach)]
    s = int(turn)
    cy = s * scene.radius_m
    steps = int(PLAN_MAX_RAD / PLAN_STEP_RAD)
    for k in range(1, steps + 1):
        alpha = k * PLAN_STEP_RAD
        if alpha >= clear:
            return None
        c, sn = math.cos(alpha), math.sin(-s * alpha)
        blocked = False
        for q in pts:
            u, w = q.x_m, q.y_m - cy
            x = c * u - sn * w
            y = sn * u + c * w + cy
            if rear <= x <= ahead and abs(y) <= half:
                blocked = True
                break
        if not blocked:
            return alpha
    return None


def _may_fire(scene: _Scene) -> list[Point]:
    """The unhandled points that may satisfy scene.plans (or scene.fires, a subset of it): a
    superset, from the index.

    A point that plans is in the rectangle 0 < x ≤ planning range, |y| ≤ W/2 + η margin +
    allowance of the virtual frame, so within the rectangle's circumscribed circle, centred
    half the planning range ahead of the virtual robot.
    """
    half = scene.plan_ahead_m / 2.0
    lateral = scene.box.width_m / 2.0 + scene.params.eta_margin_m + scene.allowance_m
    centre = Point(
        x_m=scene.vir.x_m + half * scene.frame.cos, y_m=scene.vir.y_m + half * scene.frame.sin
    )
    return near(scene.index.unhandled, centre, math.hypot(half, lateral))


def _sweep_ok(scene: _Scene, anchor: Point, turn: Turn) -> bool:
    clear = turn_clear_angle(_sweep_points(scene, turn, 0.0), turn, scene.radius_m, scene.fp, 0.0)
    return clear > needed_turn_angle(scene.local(anchor), turn, scene.radius_m)


def _sweep_points(
    scene: _Scene, turn: Turn, margin_m: float, radius_m: float | None = None
) -> tuple[Point, ...]:
    """The mapped points turn_clear_angle needs (virtual frame) for this turn and margin
    (about the avoidance turns' centre, or one ``radius_m`` to the side).

    turn_clear_angle skips every point outside the annulus r − h ≤ ρ ≤ ρ_max about the
    turning centre (the grown footprint lies inside it), and its result is a minimum over the
    rest: leaving such points out gives the same angle. near() tests the annulus in the world
    frame, widened by its margin, so only points sure to be outside are left out.
    """
    radius = scene.radius_m if radius_m is None else radius_m
    centre = turn_centre(scene.vir, turn, radius)
    _, _, h, rho_max = _sweep_bounds(radius, scene.fp, margin_m)
    local = scene.frame.local
    return tuple(local(p) for p in near(scene.index.by_x, centre, rho_max, radius - h))


def _avoidance_event(scene: _Scene, avoidance: Avoidance) -> Event:
    if avoidance.slip:  # planned from this pose: turning later would need more (plan_turn)
        return Event.START_TURN_L if avoidance.turn is Turn.LEFT else Event.START_TURN_R
    due = turn_due(
        avoidance.cluster,
        scene.vir,
        avoidance.turn,
        scene.radius_m,
        scene.fp,
        scene.params.sweep_margin_m,
    )
    if not due:
        return Event.OBSTACLE_AHEAD
    return Event.START_TURN_L if avoidance.turn is Turn.LEFT else Event.START_TURN_R


def _guard_margin_m(params: StrategyParams) -> float:
    """How far the turn guard grows the box: a point outside the box grown by this is no
    nearer it than η margin − CLEARANCE_TOLERANCE_M (at the grown rectangle's corners, √2
    times the growth), the clearance target."""
    return (params.eta_margin_m - CLEARANCE_TOLERANCE_M) / math.sqrt(2.0)


def _turn_can_go_on(scene: _Scene, turn: Turn) -> bool:
    """Whether the next steps of this turn keep every mapped point out of the box grown by
    (η margin − CLEARANCE_TOLERANCE_M)/√2: the sweep's clear angle exceeds TURN_GUARD_STEPS
    steps of rotation. A point inside that grown rectangle is nearer the box than η margin −
    tolerance (at the rectangle's corners, √2 times the growth), and one farther than that
    never is: the guard never stops a turn that keeps the target clearance."""
    margin = _guard_margin_m(scene.params)
    clear = turn_clear_angle(
        _sweep_points(scene, turn, margin), turn, scene.radius_m, scene.fp, margin
    )
    return clear > TURN_GUARD_STEPS * scene.turn_step_rad


def _corridor_clear(scene: _Scene, *, planned: bool = False) -> bool:
    """No mapped point (handled ones too) in Eq. (10)'s corridor from the box's rear to the
    look-ahead: driving straight on keeps the margin. ``planned``: the corridor plan_turn
    asked for (out to the planning range, the allowance to spare), which ends its turn."""
    half = scene.box.width_m / 2.0 + scene.params.eta_margin_m
    rear = scene.fp.x_rear_m - scene.params.eta_margin_m
    ahead = scene.lookahead_m
    if planned:
        half += scene.allowance_m
        ahead = scene.plan_ahead_m
    reach = math.hypot(max(ahead, -rear), half)
    for p in near(scene.index.by_x, scene.vir, reach):
        q = scene.local(p)
        if rear <= q.x_m <= ahead and abs(q.y_m) <= half:
            return False
    return True


def _refresh(scene: _Scene, avoidance: Avoidance) -> Avoidance:
    """The stored cluster grown by the current clusters that share a point with it (the map
    grows as the watcher sees more of the obstacle)."""
    grown = set(avoidance.cluster)
    for cluster in scene.index.clusters():
        if not avoidance.cluster.isdisjoint(cluster):  # shares a point (tested in C)
            grown.update(cluster)
    if len(grown) == len(avoidance.cluster):
        return avoidance
    return replace(avoidance, cluster=frozenset(grown))


def eq15_reversal_band_m(delta_m: float, aim_distance_m: float, heading_sigma_rad: float) -> float:
    """Eq. (15)'s band for a *reversal*: a tracking turn to the side opposite the last one
    (directly, or after Forward) needs |y_vir,D| beyond this, not δ.

    *Choice (hysteresis):* y_vir,D is the aim point's lateral offset, so a heading error θ
    moves it by distance × θ: with noisy_static's 0.3° pose heading noise, ±5 cm at 12 m,
    on top of the swing of one turn step (0.6° of rotation: 12 cm at 11 m) and the step the
    decision acts late (tick k−1's snapshot). A turn ending at δ/2 then overshot past −δ on
    noise and Eq. (15) turned back: 10-60 left/right reversals on straight stretches. A
    reversal must clear δ plus EQ15_REVERSAL_SIGMAS heading σ at the aim's distance (from
    the robots' data sheet, AgentView.noise), so noise alone does not flip the turn; without
    noise the band is δ (the paper's), and near the destination it shrinks to δ too."""
    return delta_m + EQ15_REVERSAL_SIGMAS * aim_distance_m * heading_sigma_rad


def _track_event(scene: _Scene, mode: Mode, last_turn: Turn | None = None) -> Event:
    """Eq. (15) with hysteresis (exit at δ/2, reversal beyond eq15_reversal_band_m) and the
    destination-behind rule. ``last_turn``: the side of the last tracking turn."""
    x, y = scene.aim_vir.x_m, scene.aim_vir.y_m
    delta = scene.params.delta_m
    turn: Turn | None
    if x < 0.0:
        if mode is Mode.TRACK_TURN_L:
            turn = Turn.LEFT
        elif mode is Mode.TRACK_TURN_R:
            turn = Turn.RIGHT
        else:
            turn = Turn.LEFT if y >= 0.0 else Turn.RIGHT
    elif mode is Mode.TRACK_TURN_L and y >= -delta:
        turn = Turn.LEFT if y > EQ15_EXIT_FRACTION * delta else None
    elif mode is Mode.TRACK_TURN_R and y <= delta:
        turn = Turn.RIGHT if y < -EQ15_EXIT_FRACTION * delta else None
    else:
        turn = eq15_track(y, delta)
        if turn is not None and last_turn is not None and turn is not last_turn:
            band = eq15_reversal_band_m(delta, math.hypot(x, y), scene.heading_sigma_rad)
            turn = turn if abs(y) > band else None
    if turn is None:
        return Event.DEST_AHEAD
    if TRACK_SWEEP_CHECK and scene.points:
        needed = abs(math.atan2(y, x))
        margin = scene.params.sweep_margin_m
        radius = scene.track_radius_m
        clear = turn_clear_angle(
            _sweep_points(scene, turn, margin, radius), turn, radius, scene.fp, margin
        )
        if clear < needed:
            return Event.DEST_AHEAD
    return Event.DEST_LEFT if turn is Turn.LEFT else Event.DEST_RIGHT


def _observe(
    state: FormationState, scene: _Scene
) -> tuple[Event, Avoidance | None, frozenset[Point]]:
    """Reduce the inputs to one event (priority: arrival, then the mode's own events)."""
    handled = state.handled
    box_centre = to_world(
        scene.vir, Point(x_m=scene.fp.x_front_m - scene.box.depth_m / 2.0, y_m=0.0)
    )
    to_goal = distance(box_centre, scene.destination)
    if state.mode is Mode.DONE:
        departed = to_goal > DONE_DISTANCE_M + DONE_HYSTERESIS_M
        return (Event.DEPARTED if departed else Event.NONE), None, handled
    if state.mode is Mode.STALLED:  # stopped for good: nothing to observe
        return Event.NONE, None, handled
    if to_goal <= DONE_DISTANCE_M:
        return Event.ARRIVED, None, handled

    mode = state.mode
    if mode in TRACKING or state.avoidance is None:
        new = _start_avoidance(scene)
        if new is not None:
            return _avoidance_event(scene, new), new, handled
        tracking = mode if mode in TRACKING else Mode.TRACK_FORWARD
        last_turn = _last_track_turn(state.last_track_turn, mode) if mode in TRACKING else None
        return _track_event(scene, tracking, last_turn), None, handled

    avoidance = _refresh(scene, state.avoidance)
    if mode is Mode.AVOID_APPROACH:
        event = _avoidance_event(scene, avoidance)
        return (Event.NONE if event is Event.OBSTACLE_AHEAD else event), avoidance, handled
    if mode in AVOID_TURNS:
        abeam = eq14_turn_end(scene.local(avoidance.anchor))
        if abeam and not any(scene.fires(p) for p in sorted(avoidance.cluster)):
            return Event.TURN_END, avoidance, handled
        if avoidance.slip and _corridor_clear(scene, planned=not avoidance.correction):
            return Event.TURN_END, avoidance, handled
        if _turn_can_go_on(scene, avoidance.turn):
            return Event.NONE, avoidance, handled
        # The turn's geometry allows no more: straight on if the way ahead is clear, else
        # the other side (once), else stop.
        if _corridor_clear(scene):
            return Event.TURN_END, avoidance, handled
        event, flipped, _ = _expired(mode, avoidance, "")
        return event, flipped, handled
    # AVOID_PASS
    new = _start_avoidance(scene, avoidance.cluster)
    if new is not None:
        return _avoidance_event(scene, new), new, handled
    behind = -scene.params.pass_margin_m
    if all(scene.local(p).x_m <= behind for p in avoidance.cluster):
        return Event.PASSED, None, handled | avoidance.cluster
    return Event.NONE, avoidance, handled


# ---------------------------------------------------------------------- unscanned ground


def scan_corridor(scene: _Scene) -> Corridor:
    """The ground that must be known before the formation moves: Eq. (10)'s corridor (box
    width + η margin) from the box's front out to the planning range, or the destination if
    nearer: what the formation decides its avoidance over."""
    half = scene.box.width_m / 2.0 + scene.params.eta_margin_m
    return Corridor(scene.fp.x_front_m, min(scene.plan_ahead_m, scene.dest_dist_m), half)


TURNING: dict[Mode, tuple[Turn, bool]] = {  # the turn, and whether it is Eq. (15)'s
    Mode.TRACK_TURN_L: (Turn.LEFT, True),
    Mode.TRACK_TURN_R: (Turn.RIGHT, True),
    Mode.AVOID_TURN_L: (Turn.LEFT, False),
    Mode.AVOID_TURN_R: (Turn.RIGHT, False),
}


def unscanned_ahead(scene: _Scene, mode: Mode) -> Point | None:
    """Ground nobody scanned where the formation is about to drive in ``mode``, or None: the
    map there is known. Going straight on: the nearest unscanned point of scan_corridor (up
    to the first mapped point in it). Turning, the heading only passes: an unscanned cell the
    turn's next TURN_GUARD_STEPS steps would sweep (its centre standing for the whole cell, so
    the footprint grown by half a cell's diagonal); and in Eq. (15)'s tracking turns also
    scan_corridor ahead out to the turn look-ahead only (what an avoidance turn started now
    would sweep): without it a turn towards a wall nobody mapped brought the box too near it
    to go round once it was mapped; out to the planning range, as going straight on, the
    U-turn of target_behind held 15 times, the box sliding off the pushers at each (40 mm). A
    perception that says nothing of its coverage (older watcher or recording) is taken as
    the whole truth, as before."""
    coverage = scene.coverage
    if coverage is None or mode not in MOVING:
        return None
    if mode not in TURNING:
        return first_unscanned(coverage, scene.vir, scan_corridor(scene), scene.index.by_x)
    turn, tracking = TURNING[mode]
    swept = _unscanned_swept(scene, coverage, turn, tracking)
    if swept is not None or not tracking:
        return swept
    near = replace(scan_corridor(scene), x_to_m=min(scene.lookahead_m, scene.dest_dist_m))
    return first_unscanned(coverage, scene.vir, near, scene.index.by_x)


def _unscanned_swept(
    scene: _Scene, coverage: CoverageView, turn: Turn, tracking: bool
) -> Point | None:
    """The nearest unscanned cell centre the turn's next TURN_GUARD_STEPS steps sweep."""
    radius = scene.track_radius_m if tracking else scene.radius_m
    margin = coverage.cell_m * math.sqrt(0.5)
    a, b, h, rho_max = _sweep_bounds(radius, scene.fp, margin)
    centre = turn_centre(scene.vir, turn, radius)
    swept = []
    for p in unscanned_near(coverage, centre, rho_max, radius - h):
        q = scene.local(p)
        if not (a <= q.x_m <= b and abs(q.y_m) <= h):  # under the formation: it is there
            swept.append((q, p))
    if not swept:
        return None
    local = tuple(q for q, _ in swept)
    clear = turn_clear_angle(local, turn, radius, scene.fp, margin)
    if clear > TURN_GUARD_STEPS * scene.turn_step_rad:
        return None
    return min(swept, key=lambda qp: (distance(scene.vir, qp[1]), qp[1]))[1]


def unscanned_after(scene: _Scene, turn: Turn, alpha_rad: float) -> Point | None:
    """The nearest unscanned point of the corridor (scan_corridor's) the formation would face
    after turning ``alpha_rad`` about this turn's centre, or None: known ground. A corridor
    plan_turn found clear of mapped points is clear only where somebody looked (a wall whose
    middle nobody scanned shows a gap in the map)."""
    if scene.coverage is None:
        return None
    s = int(turn)
    centre = turn_centre(scene.vir, turn, scene.radius_m)
    c, sn = math.cos(s * alpha_rad), math.sin(s * alpha_rad)
    dx, dy = scene.vir.x_m - centre.x_m, scene.vir.y_m - centre.y_m
    after = Pose(
        x_m=centre.x_m + c * dx - sn * dy,
        y_m=centre.y_m + sn * dx + c * dy,
        theta_rad=scene.vir.theta_rad + s * alpha_rad,
    )
    return first_unscanned(scene.coverage, after, scan_corridor(scene), scene.index.by_x)


def _observe_known(
    state: FormationState, scene: _Scene
) -> tuple[Event, Avoidance | None, frozenset[Point], Point | None]:
    """_observe, held where the ground is unknown: UNSCANNED (and the point) when the mode it
    is in — or, holding, the mode it would go on in — would drive into ground nobody scanned
    (unscanned_ahead), or would start a turn to a corridor nobody scanned (a slip plan,
    unscanned_after); a hold whose ground is known goes on (SCANNED, then the mode it held
    in). Everything the hold needs is recomputed each step from the perception."""
    held = state.mode is Mode.WAIT_SCAN
    looking = replace(state, mode=state.previous) if held else state
    unscanned = unscanned_ahead(scene, looking.mode)
    if unscanned is None:
        event, avoidance, handled = _observe(looking, scene)
        if avoidance is not None and avoidance.slip and event in STARTS:
            unscanned = unscanned_after(scene, avoidance.turn, avoidance.plan_rad)
    if unscanned is not None:
        return Event.UNSCANNED, state.avoidance, state.handled, unscanned
    if held:
        return Event.SCANNED, state.avoidance, state.handled, None
    return event, avoidance, handled, None


# ---------------------------------------------------------------------- the progress watchdog

PROGRESS_STEP_M = 0.5  # what counts as progress: the leg's cost down by this (see below)
SLOWEST_FRACTION = 0.5  # = pusher.MAX_SLOW: the formation feedback takes at most half a wheel
DEFAULT_CONTROL_DT_S = 0.1  # SimSpec's default control period (10 Hz)


@dataclass(frozen=True, slots=True)
class WatchLimits:
    """The watchdog's bounds, in steps, derived from the formation's geometry and speeds.

    * v_min, the slowest a moving mode legitimately drives the virtual robot: cruise speed
      r·φ̇_MAX, times (1 − SLOWEST_FRACTION) for the formation feedback, times R/(R + D/2 +
      d/2) in a turn (the virtual robot is inside the outer wheel, which runs at φ̇_MAX).
    * stall: a leg's cost must fall by PROGRESS_STEP_M within PROGRESS_STEP_M / v_min
      (3.1 s with the paper's robots and R = 3 m). PROGRESS_STEP_M is 50 times the 1 cm pose
      noise of noisy_static, so noise cannot fake progress, and shorter than any leg's length.
    * track: tracking may legitimately move away from the destination for half a turn (a
      destination behind, Eq. (15)'s keep-turning rule): (π·R_t + PROGRESS_STEP_M) / v_min,
      with R_t the tracking turns' radius and v_min at it (78 s at R_t = 4 m).
    * over-turn: an avoidance turn that has rotated more than π has turned the formation round;
      no obstacle needs that (the other side is nearer).
    """

    stall_steps: int
    track_steps: int
    over_turn_rad: float = math.pi

    @staticmethod
    def of(
        robot: RobotParams,
        radius_m: float,
        spacing_m: float,
        dt_s: float,
        track_radius_m: float | None = None,
    ) -> WatchLimits:
        """``radius_m``: the avoidance turns'; ``track_radius_m`` the tracking turns' (None:
        the same)."""
        cruise = robot.wheel_radius_m * robot.phi_max_radps

        def v_min(radius: float) -> float:
            inside = radius / (radius + spacing_m / 2.0 + robot.axle_m / 2.0)
            return cruise * (1.0 - SLOWEST_FRACTION) * inside

        r_track = radius_m if track_radius_m is None else track_radius_m
        stall = PROGRESS_STEP_M / v_min(radius_m)
        track = (math.pi * r_track + PROGRESS_STEP_M) / v_min(r_track)
        return WatchLimits(math.ceil(stall / dt_s), math.ceil(track / dt_s))


def _leg(mode: Mode) -> str:
    return "track" if mode in TRACKING else str(mode)


def _leg_cost(scene: _Scene, mode: Mode, avoidance: Avoidance | None, turned_rad: float) -> float:
    """What the leg is making smaller: the distance to the aim point (tracking), to the obstacle
    (approach), minus the arc turned (turn), the cluster's farthest point ahead (pass)."""
    if mode in TRACKING or avoidance is None:
        return math.hypot(scene.aim_vir.x_m, scene.aim_vir.y_m)
    if mode is Mode.AVOID_APPROACH:
        return distance(scene.vir, avoidance.anchor)
    if mode in AVOID_TURNS:
        return -turned_rad * scene.radius_m
    return max(scene.local(p).x_m for p in avoidance.cluster)


def _watch(
    state: FormationState,
    scene: _Scene,
    mode: Mode,
    avoidance: Avoidance | None,
    limits: WatchLimits,
) -> tuple[Progress, str | None]:
    """The leg's progress after this step, and why it has expired (None: it has not)."""
    heading = scene.vir.theta_rad
    old = state.progress
    same = (
        old is not None
        and old.leg == _leg(mode)
        and (state.avoidance is None) == (avoidance is None)
        and (
            avoidance is None
            or state.avoidance is None
            or state.avoidance.anchor == avoidance.anchor
        )
    )
    if not same or old is None:
        return Progress(_leg(mode), _leg_cost(scene, mode, avoidance, 0.0), 0, 0.0, heading), None
    turned = old.turned_rad
    if mode in AVOID_TURNS and avoidance is not None:
        turned += int(avoidance.turn) * wrap_angle(heading - old.heading_rad)
    cost = _leg_cost(scene, mode, avoidance, turned)
    if cost <= old.best_m - PROGRESS_STEP_M or _goal_moved(state, mode, avoidance, cost):
        progress = Progress(old.leg, cost, 0, turned, heading)
    else:
        progress = Progress(old.leg, old.best_m, old.stalled_steps + 1, turned, heading)
    limit = limits.track_steps if mode in TRACKING else limits.stall_steps
    if progress.stalled_steps > limit:
        return progress, f"{mode}: no progress for {progress.stalled_steps} steps (bound {limit})"
    if mode in AVOID_TURNS and turned > limits.over_turn_rad:
        return progress, f"{mode}: turned {math.degrees(turned):.0f}° without clearing the way"
    return progress, None


def _goal_moved(
    state: FormationState, mode: Mode, avoidance: Avoidance | None, cost: float
) -> bool:
    """A pass whose obstacle's map grew farther ahead (a pass decided at the planning range
    sees the obstacle's far side mapped while it drives): its cost rose with information,
    not for want of progress, so the mark is set afresh. The map's cells are finite, so
    this cannot postpone the bound for ever."""
    old = state.avoidance
    return (
        mode is Mode.AVOID_PASS
        and avoidance is not None
        and old is not None
        and len(avoidance.cluster) > len(old.cluster)
        and state.progress is not None
        and cost > state.progress.best_m
    )


def _expired(
    mode: Mode, avoidance: Avoidance | None, why: str
) -> tuple[Event, Avoidance | None, str]:
    """What an expired leg does: an avoidance turn tries the other side once; a pass that
    stopped gaining gives the avoidance up and tracks again (the cluster is not marked
    handled, so if it is still in the way Eq. (10) plans a fresh avoidance from where the
    formation is: e.g. after a partner froze and the pair re-formed mid-pass); else stop."""
    if mode in AVOID_TURNS and avoidance is not None and not avoidance.replanned:
        other = Turn(-int(avoidance.turn))
        flipped = replace(avoidance, turn=other, replanned=True)
        return (Event.REPLAN_L if other is Turn.LEFT else Event.REPLAN_R), flipped, ""
    if mode is Mode.AVOID_PASS:
        return Event.PASSED, None, ""
    return Event.NO_PROGRESS, avoidance, why


def formation_step(
    state: FormationState,
    left: Pose,
    right: Pose,
    perception: PerceptionView | None,
    params: StrategyParams,
    robot: RobotParams,
    box: BoxSpec,
    *,
    partner_ok: bool = True,
    control_dt_s: float = DEFAULT_CONTROL_DT_S,
    map_allowance_m: float = 0.0,
    heading_sigma_rad: float = 0.0,
    between: Sequence[Pose] = (),
) -> FormationState:
    """One decision of the formation from both pushers' poses (of the same tick) and the
    watcher's perception. With k > 2 pushers ``left`` and ``right`` are the outer two (pusher 1
    and pusher k) and ``between`` the others, from the left: the virtual robot is the centroid
    of all k (formation_centre), the shape the feedback holds is the outer pair's.
    ``perception`` None (stale or never received) or ``partner_ok`` False (a partner's state
    is stale) ⇒ STOP, keeping the avoidance to resume it.
    ``control_dt_s`` is the time between steps: the progress watchdog counts steps.
    ``map_allowance_m`` (mapping.map_allowance_m) and ``heading_sigma_rad`` (the pose heading
    noise) come from the sensors' noise figures: the planner's allowance for the map's edges,
    and Eq. (15)'s reversal band."""
    index = state.index
    scene: _Scene | None = None
    progress, reason = state.progress, state.stall_reason
    unscanned: Point | None = None
    if perception is None or not partner_ok or perception.destination is None:
        event, avoidance, handled = Event.HALT, state.avoidance, state.handled
    elif state.mode is Mode.STOP:
        event, avoidance, handled = Event.RESUME, state.avoidance, state.handled
    else:
        scene = _scene(
            state, left, right, perception, perception.destination, params, robot, box,
            control_dt_s, map_allowance_m, heading_sigma_rad, between,
        )  # fmt: skip
        index = scene.index
        event, avoidance, handled, unscanned = _observe_known(state, scene)
    mode = next_mode(state.mode, event, state.previous)
    waited = state.scan_wait_steps + 1 if mode is Mode.WAIT_SCAN else 0
    if waited * control_dt_s > SCAN_WAIT_MAX_S and unscanned is not None:
        reason = (
            f"wait_scan: the ground ahead at ({unscanned.x_m:.2f}, {unscanned.y_m:.2f}) m "
            f"unscanned for {waited * control_dt_s:.0f} s (bound {SCAN_WAIT_MAX_S:.0f} s)"
        )
        event = Event.NO_PROGRESS
        mode = next_mode(mode, event, state.previous)
    if scene is not None and mode in (
        *TRACKING,
        Mode.AVOID_APPROACH,
        Mode.AVOID_PASS,
        *AVOID_TURNS,
    ):
        limits = WatchLimits.of(
            robot, scene.radius_m, state.spacing_m, control_dt_s, scene.track_radius_m
        )
        progress, why = _watch(state, scene, mode, avoidance, limits)
        if why is not None:
            event, avoidance, reason = _expired(mode, avoidance, why)
            mode = next_mode(mode, event, state.previous)
            progress = None  # the re-planned leg starts afresh
    elif scene is not None and mode is not Mode.WAIT_SCAN:
        progress = None  # DONE or STALLED: no leg to watch (a hold keeps its leg's)
    if event is Event.NO_PROGRESS and not reason:
        reason = f"{state.mode}: the turn would touch an obstacle and the way ahead is blocked"
    previous = state.mode if state.mode not in HOLDS else state.previous
    if mode not in (*HOLDS, Mode.AVOID_APPROACH, Mode.AVOID_PASS, *AVOID_TURNS):
        avoidance = None
    measured = (
        measure_shape(left, right) if scene is None else _shape(left, right, scene.q2, scene.q3)
    )
    shape = filter_shape(state.shape, measured)
    return FormationState(
        mode, previous, state.spacing_m, avoidance, handled, shape, progress, reason,
        _last_track_turn(state.last_track_turn, mode), index,
        unscanned if mode is Mode.WAIT_SCAN else None, waited,
    )  # fmt: skip


def _last_track_turn(before: Turn | None, mode: Mode) -> Turn | None:
    """The side of the last tracking turn after a step into ``mode``."""
    if mode is Mode.TRACK_TURN_L:
        return Turn.LEFT
    if mode is Mode.TRACK_TURN_R:
        return Turn.RIGHT
    return before if mode in (Mode.TRACK_FORWARD, *HOLDS) else None
