"""The toy world's road users and its expert, on the hidden state (``worlds/toy.py`` draws them).

The ego's dynamics, the lead car, the traffic lights, the crossing pedestrian, the hidden
state they make up (:class:`ToyState`), and the scripted expert (the Intelligent Driver
Model) that acts on it. Nothing here draws a pixel; the image policy sees none of it.

Units: metres and steps. One step moves a car its speed in metres.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SOURCE_SHA256 = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()

# --- ego dynamics -----------------------------------------------------------
THROTTLE_GAIN = 0.08  # m/step^2 per unit of positive action
BRAKE_GAIN = 0.16  # m/step^2 per unit of negative action
DRAG = 0.04  # fraction of speed lost per step (full throttle tops out at 2 m/step)
MAX_SPEED = 2.0  # m/step

# --- the lead car -------------------------------------------------------------
LEAD_CRUISE_RANGE = (0.6, 1.3)  # m/step, drawn per episode and again at each speed change
LEAD_ACCELERATION = 0.04  # m/step^2 towards a higher cruise speed (and when it drives off)
LEAD_EASE = 0.03  # m/step^2 towards a lower cruise speed
LEAD_START_GAP_RANGE = {"regular": (8.0, 14.0), "dense": (5.0, 9.0)}  # m, bumper to bumper at reset
LEAD_STOPS = {"regular": 2, "dense": 3}  # full stops per route
LEAD_CHANGES = {"regular": 1, "dense": 2}  # changes of cruise speed per route
LEAD_BRAKING_RANGE = {"regular": (0.03, 0.08), "dense": (0.06, 0.12)}  # m/step^2 of a stop
LEAD_WAIT_RANGE = (15, 40)  # steps the lead stands at each stop
DENSITIES = ("regular", "dense")  # NoCrash's traffic columns
TRAFFICS = DENSITIES + ("mixed",)  # "mixed": one density drawn per episode
JUNCTION_AT = {"regular": 95.0, "dense": 80.0}  # m along the route: the lead car turns off here, the lights follow
LEAD_TURN_RATE = 0.5  # m/step sideways while it turns off
FREE_GAP = 200.0  # m: the "gap" once no car is ahead in the lane

# --- traffic lights -----------------------------------------------------------------
LIGHTS = {"regular": 1, "dense": 2}  # traffic lights per route, past the junction, each with a stop line
LIGHT_TRIGGER_RANGE = (22.0, 28.0)  # m: a light turns red when the ego is this far from its stop line
LIGHT_MIN_DISTANCE = 15.0  # m: an ego already nearer when it would turn red drives through on green
LIGHT_RED_RANGE = (50, 80)  # steps a light stays red, then green for good
LIGHT_SIZE = 2.0  # m, the lamp's side, on the right kerb just before the stop line
LIGHT_STOP_GAP = 4.0  # m: the expert stops this far before a red light's line (4 m of room for a learner's error)
LIGHT_HOLD_BELOW = 0.2  # m/step: slower than this at a red light, the expert holds the brake
STOP_LINE_WIDTH = 1.0  # m, across the road; drawn red while its light is red

# --- the expert: the Intelligent Driver Model on the hidden state ---------------
IDM_DESIRED_SPEED = 1.6  # m/step on a free road
IDM_HEADWAY = 2.5  # steps: the time gap it keeps
IDM_MIN_GAP = 2.5  # m: the gap it stops at
IDM_ACCELERATION = 0.06  # m/step^2, its largest wish to speed up
IDM_COMFORT_BRAKING = 0.08  # m/step^2
HOLD_BRAKE_BELOW = 0.05  # m/step: standing (nearly) still and not wishing to go, it holds the brake

# --- geometry (metres) ------------------------------------------------------
ROAD_HALF_WIDTH = 4.0
VIEW_HALF_WIDTH = 8.0
CAR_HALF_WIDTH = 1.0
CAR_LENGTH = 3.0
VIEW_AHEAD = 29.0  # metres visible beyond the car's front bumper (at 32 px: 1 m per row)

# --- a pedestrian crossing past the junction: the copycat's trigger ---------------------
CROSSING_AFTER_JUNCTION = (15.0, 25.0)  # m past the junction where one pedestrian per route crosses
PED_HALF_SIZE = 0.5  # m: a 1 m square (the env's default `pedestrian_size`; a setting, since world E of issue 40)
PED_START_X = (4.6, 5.6)  # m: waiting on the right sidewalk
PEDESTRIAN_SPEED = 0.15  # m/step, the pedestrians' typical pace (the env's `pedestrian_speed`: the copycat knob)
PED_SPEED_SPREAD = (2 / 3, 4 / 3)  # each pedestrian walks at this fraction of it (0.1-0.2 m/step: 37-74 steps to
# clear the lane)
PED_TRIGGER = VIEW_AHEAD + 1.0  # m: the pedestrian steps out just before it comes into view (once the lead car has
# left the lane), so that a pedestrian in view on a free road is one on its way (a pedestrian standing at the kerb
# until the ego came near would make the expert's braking start at a moment no frame shows)
PED_CLEAR_MARGIN = 0.8  # m: the lane is clear once the pedestrian is this far past the car's left side
PED_STAND_X = -3.0  # m: where the pedestrian stops, past the lane, and stands for good
CROSSING_STOP_GAP = 4.0  # m: the expert stops this far before a blocking pedestrian
CROSSING_BRAKING = 0.035  # m/step^2: the b of its braking curve before a crossing pedestrian (crossing_acceleration)
CROSSING_SPEED_GAIN = 0.3  # its wished acceleration per m/step above the curve
ROUTE_LENGTH, ROUTE_LENGTH_WITH_CROSSING = 160.0, 180.0  # m, the routes' lengths without and with the crossing
LIGHTS_AFTER_CROSSING = 30.0  # m: the first light's slot begins this far past the crossing (never red while
# the ego waits for the pedestrian)

NEAREST = {0: "free", 1: "lead", 2: "light", 3: "crossing"}  # ToyState.nearest's codes: the free road, the lead car,
# a traffic light's stop line, a crossing
NEAREST_WITHIN = VIEW_AHEAD  # m: what is in view (a car that stopped far short of the crossing stopped for it)


def constants() -> dict:
    """This module's constants (``worlds.toy.world_constants`` adds the drawing's and hashes both sources)."""
    return {k: v for k, v in globals().items() if k.isupper() and isinstance(v, (int, float, tuple, dict))}


@dataclass
class LeadEvent:
    """Something the lead car does once its position passes ``y``: stop (and wait) or change its cruise speed."""

    y: float
    kind: str  # "stop" or "change"
    braking: float = 0.0  # m/step^2 of a stop
    wait: int = 0  # steps of a stop
    cruise: float = 0.0  # the new cruise speed of a change


@dataclass
class LeadCar:
    """The lead car: a scripted driver with a cruise speed, full stops and speed changes."""

    y: float  # its rear bumper, along the route (m)
    speed: float
    cruise: float
    events: list[LeadEvent]
    turn_at: float = float("inf")  # it turns off the road once its rear passes this point
    x: float = 0.0  # lateral offset: 0 in the lane, growing while it turns off
    mode: str = "cruise"  # "cruise", "braking", "waiting", "turning"
    braking: float = 0.0
    wait_left: int = 0
    acceleration: float = 0.0  # its last speed change (m/step^2), for the analyses

    @property
    def in_lane(self) -> bool:
        """Whether it still overlaps the ego's lane (a turning car stops counting once it is a car's width out)."""
        return self.x < 2 * CAR_HALF_WIDTH

    def step(self) -> None:
        if self.mode == "cruise" and self.y >= self.turn_at:
            self.mode = "turning"
        if self.mode == "turning":
            self.x += LEAD_TURN_RATE
        while self.events and self.y >= self.events[0].y and self.mode == "cruise":
            event = self.events.pop(0)
            if event.kind == "stop":
                self.mode, self.braking, self.wait_left = "braking", event.braking, event.wait
            else:
                self.cruise = event.cruise
        before = self.speed
        if self.mode == "braking":
            self.speed = max(self.speed - self.braking, 0.0)
            if self.speed == 0.0:
                self.mode = "waiting"
        elif self.mode == "waiting":
            self.wait_left -= 1
            if self.wait_left <= 0:
                self.mode = "cruise"
        elif self.speed < self.cruise:
            self.speed = min(self.speed + LEAD_ACCELERATION, self.cruise)
        else:
            self.speed = max(self.speed - LEAD_EASE, self.cruise)
        self.acceleration = self.speed - before
        self.y += self.speed


@dataclass
class TrafficLight:
    """A traffic light with its stop line at ``y``: green, red once (when the ego comes near), then green for good."""

    y: float
    trigger: float  # the ego's distance to the line that turns it red
    red_steps: int
    state: str = "green"  # "green", "red", "spent" (green for good)
    red_left: int = 0

    def step(self, ego_front: float) -> None:
        distance = self.y - ego_front
        if self.state == "green" and LIGHT_MIN_DISTANCE <= distance <= self.trigger:
            self.state, self.red_left = "red", self.red_steps
        elif self.state == "green" and distance < LIGHT_MIN_DISTANCE:
            self.state = "spent"  # the ego came too close before the lead had passed: it drives through on green
        elif self.state == "red":
            self.red_left -= 1
            if self.red_left <= 0:
                self.state = "spent"

    @property
    def red(self) -> bool:
        """What the lamp shows (and what a crossing on red is counted by)."""
        return self.state == "red"



@dataclass
class Pedestrian:
    """A pedestrian on the right sidewalk who crosses once, right to left, when the ego comes near."""

    y: float  # along the route (m): the middle of the crossing
    x: float  # lateral (m), 0 is the lane's centre
    speed: float  # m/step while walking
    mode: str = "waiting"  # "waiting", "walking", "standing" (past the lane, for good)
    half_size: float = PED_HALF_SIZE  # m: half the side of its square (the env's `pedestrian_size` / 2)

    @property
    def cleared(self) -> bool:
        """Whether it has walked past the ego's lane (with the expert's margin)."""
        return self.x < -(CAR_HALF_WIDTH + self.half_size + PED_CLEAR_MARGIN)

    def blocking(self, ego_front: float) -> bool:
        """Whether it makes the expert stop: walking, not yet clear of the lane, and not yet passed."""
        return self.mode == "walking" and not self.cleared and self.y + self.half_size > ego_front - CAR_LENGTH

    def step(self, ego_front: float, lane_free: bool) -> None:
        if self.mode == "waiting" and lane_free and self.y - ego_front < PED_TRIGGER:
            self.mode = "walking"
        if self.mode == "walking":
            self.x = max(self.x - self.speed, PED_STAND_X)
            if self.x <= PED_STAND_X:
                self.mode = "standing"


@dataclass
class ToyState:
    """The hidden state: everything the expert and the analyses see, the image policy never."""

    t: int = 0
    car_y: float = 0.0  # the ego's front bumper
    speed: float = 0.0
    prev_action: float = 0.0
    traffic: str = "regular"
    lead: LeadCar = field(default_factory=lambda: LeadCar(y=10.0, speed=1.0, cruise=1.0, events=[]))
    lights: list[TrafficLight] = field(default_factory=list)
    pedestrians: list[Pedestrian] = field(default_factory=list)
    red_lights_run: int = 0  # stop lines crossed on red
    red_lights_met: int = 0  # lights that were red while the ego was before their line

    def red_light_ahead(self) -> TrafficLight | None:
        """The nearest red light whose stop line is still ahead of the ego's front bumper."""
        ahead = [light for light in self.lights if light.red and light.y > self.car_y]
        return min(ahead, key=lambda light: light.y) if ahead else None

    def crossing_ahead(self) -> Pedestrian | None:
        """The nearest pedestrian who blocks the ego's way now."""
        ahead = [ped for ped in self.pedestrians if ped.blocking(self.car_y)]
        return min(ahead, key=lambda ped: ped.y) if ahead else None

    def nearest(self, within: float = NEAREST_WITHIN) -> int:
        """What stands nearest ahead within ``within`` metres: a :data:`NEAREST` code (0: nothing).

        The analyses name a stop by it: a restart behind the lead car, at a light, at a crossing.
        """
        found = []
        if self.lead.in_lane and self.gap < within:
            found.append((self.gap, 1))
        found += [(light.y - self.car_y, 2) for light in self.lights if 0.0 < light.y - self.car_y < within]
        found += [(ped.y - self.car_y, 3) for ped in self.pedestrians if -CAR_LENGTH < ped.y - self.car_y < within]
        return min(found)[1] if found else 0

    @property
    def gap(self) -> float:
        """Metres from the ego's front bumper to the lead's rear one (:data:`FREE_GAP` once it has turned off)."""
        return self.lead.y - self.car_y if self.lead.in_lane else FREE_GAP

    @property
    def closing_speed(self) -> float:
        """How fast the gap shrinks (m/step): the motion one frame does not show (0 once the lane is free)."""
        return self.speed - self.lead.speed if self.lead.in_lane else 0.0


def idm_acceleration(speed: float, gap: float, closing_speed: float) -> float:
    """The Intelligent Driver Model's wished acceleration (m/step^2) behind an obstacle ``gap`` metres ahead."""
    gap = max(gap, 1e-3)
    wished_gap = IDM_MIN_GAP + max(0.0, speed * IDM_HEADWAY
                                   + speed * closing_speed / (2.0 * np.sqrt(IDM_ACCELERATION * IDM_COMFORT_BRAKING)))
    return IDM_ACCELERATION * (1.0 - (speed / IDM_DESIRED_SPEED) ** 4 - (wished_gap / gap) ** 2)


def expert_acceleration(state: ToyState) -> float:
    """The expert's wished acceleration: the IDM behind the lead car, and behind a red light's stop line.

    It treats the stop line as a car standing :data:`LIGHT_STOP_GAP` - :data:`IDM_MIN_GAP` metres
    past it, so it stops ``LIGHT_STOP_GAP`` metres before the line.
    """
    wished = idm_acceleration(state.speed, state.gap, state.closing_speed)
    light = state.red_light_ahead()
    if light is not None:
        to_line = light.y - state.car_y - (LIGHT_STOP_GAP - IDM_MIN_GAP)
        wished = min(wished, idm_acceleration(state.speed, to_line, state.speed))
    ped = state.crossing_ahead()
    if ped is not None:
        wished = min(wished, crossing_acceleration(state.speed, ped.y - ped.half_size - state.car_y))
    return wished


def crossing_acceleration(speed: float, distance: float) -> float:
    """Before a crossing pedestrian ``distance`` metres ahead: track the braking curve
    ``v(d) = sqrt(2 b (d - CROSSING_STOP_GAP))`` with ``b`` = :data:`CROSSING_BRAKING`.

    Early and gentle, where the IDM (a car-follower) keeps speed until late and then brakes as
    hard as it can: a late, hard stop is one a learner that brakes a little late cannot make
    (measured: OURS hit the pedestrian in 57% of its episodes behind an IDM expert, H = 6,
    lite, seed 0). From the first toy world (pedestrians only, commit ``fab689d``).
    """
    allowed = np.sqrt(2.0 * CROSSING_BRAKING * max(distance - CROSSING_STOP_GAP, 0.0))
    return CROSSING_SPEED_GAIN * (allowed - speed)


def expert_action(state: ToyState) -> float:
    """The scripted expert's action: the pedal that gives the IDM's acceleration; the brake held while waiting.

    It holds the brake when (nearly) standing and not wishing to go, and at a red light or a
    blocking pedestrian as soon as it is slower than :data:`LIGHT_HOLD_BELOW`: it never creeps
    towards a red light's line or a crossing pedestrian.
    """
    wished = expert_acceleration(state)
    if state.speed < HOLD_BRAKE_BELOW and wished < 0.1 * IDM_ACCELERATION:
        return -1.0
    if state.speed < LIGHT_HOLD_BELOW and (state.red_light_ahead() is not None or state.crossing_ahead() is not None):
        return -1.0
    force = wished + DRAG * state.speed  # what the engine or the brake must supply
    action = force / THROTTLE_GAIN if force > 0 else force / BRAKE_GAIN
    return float(np.clip(action, -1.0, 1.0))
