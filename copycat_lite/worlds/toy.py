"""The copycat toy world: an ego car following a lead car through stop-and-go traffic.

After the paper's Fig. 2 and its NoCrash benchmark (taught in
``notebooks/01_copycat_toy.ipynb``). The agent sees a small top-down image of the
road ahead: its own car at the bottom, the lead car somewhere above. The action is
one number in [-1, 1]: throttle when positive, brake when negative.

**One frame is not enough.** A frame shows the gap to the lead car, but neither car's
speed: the ego's speed is never drawn, the lead has no brake lights. A gap of 6 m
is comfortable behind a lead driving away and an emergency behind a lead that has
just braked hard; only two frames tell them apart (the gap's change is the closing
speed; the road texture's shift is the ego's own speed). This is the paper's
"the agent can not observe the motion of the surrounding agent, as well as that of
itself" in one dimension.

**History invites the copycat.** The scripted expert is a car-following controller
(the Intelligent Driver Model, Treiber, Hennecke and Helbing 2000) on the hidden
state: its action is a smooth function of gap, speed and closing speed, so the
previous action (readable from the texture's acceleration over three frames)
predicts the next one almost everywhere. It holds the brake while waiting behind a
stopped lead; the one place the shortcut is fatal is the restart (the copycat keeps
braking: a timeout).

**Why residuals carry the motion.** The expert's one-step action change is, to first
order, the gap's change (the closing speed) times the action's sensitivity to the
gap, plus the lead's acceleration: predicting ``a_t - a_{t-1}`` *requires* the
motion a single frame lacks, which is what OURS's memory stream is trained on.

NoCrash analogue: conditions ``town`` (``"A"`` trains; ``"B"``: another road surface,
lane marking and kerb) x ``weather`` (``"clear"`` trains; ``"dusk"``: another
palette) x ``traffic`` (``"regular"``: two stops and one speed change of the lead per
route; ``"dense"``: three harder stops, two changes and less room to start with;
``"mixed"``: one of them drawn per episode, what the demonstrations use). Episodes
end ``success`` (end of the route), ``collision`` (the lead car hit) or
``timeout``; driving flat out ends in the lead car.

Units: metres and steps. One step moves a car its speed in metres.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

_SOURCE_SHA256 = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()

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

# --- conditions: the towns' road surfaces and the weathers' palettes ---------------
TOWNS = {
    # sidewalk_outer: the kerb's outer edge; texture_patch: metres per asphalt patch
    "A": {"sidewalk_outer": 6.0, "dash_period": 6.0, "dash_length": 3.0, "dash_x": 3.6, "texture_patch": 1.0,
          "texture_contrast": 18.0},
    "B": {"sidewalk_outer": 5.0, "dash_period": 4.0, "dash_length": 1.5, "dash_x": 3.0, "texture_patch": 2.0,
          "texture_contrast": 24.0},
}
WEATHERS = {
    "clear": {"grass": (70, 125, 70), "sidewalk": (165, 165, 160), "road": (60, 60, 66), "dash": (235, 235, 235),
              "car": (40, 110, 230), "lead": (235, 170, 30), "red": (235, 40, 40), "green": (40, 215, 90)},
    "dusk": {"grass": (45, 70, 60), "sidewalk": (115, 110, 120), "road": (42, 40, 52), "dash": (190, 185, 150),
             "car": (40, 110, 230), "lead": (235, 170, 30), "red": (165, 80, 75), "green": (95, 145, 90)},
}
# NoCrash's conditions (its Table 2): the training town and weather, a new weather, a new town, both new
CONDITIONS = {"training": {"town": "A", "weather": "clear"}, "new_weather": {"town": "A", "weather": "dusk"},
              "new_town": {"town": "B", "weather": "clear"}, "new_town_weather": {"town": "B", "weather": "dusk"}}
HELDOUT_CONDITIONS = ("new_weather", "new_town", "new_town_weather")
COLORS = WEATHERS["clear"]


def world_constants() -> dict:
    """Every constant that shapes the world, and its code's hash (the demonstrations' and models' cache key).

    The hash matters: a change of how the world draws or moves (no constant changed) must
    not reuse demonstrations collected before it (it once did: a lamp moved, the cache stayed).
    """
    constants = {k: v for k, v in globals().items() if k.isupper() and isinstance(v, (int, float, tuple, dict))}
    return {**constants, "source_sha256": _SOURCE_SHA256}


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
class ToyState:
    """The hidden state: everything the expert and the analyses see, the image policy never."""

    t: int = 0
    car_y: float = 0.0  # the ego's front bumper
    speed: float = 0.0
    prev_action: float = 0.0
    traffic: str = "regular"
    lead: LeadCar = field(default_factory=lambda: LeadCar(y=10.0, speed=1.0, cruise=1.0, events=[]))
    lights: list[TrafficLight] = field(default_factory=list)
    red_lights_run: int = 0  # stop lines crossed on red
    red_lights_met: int = 0  # lights that were red while the ego was before their line

    def red_light_ahead(self) -> TrafficLight | None:
        """The nearest red light whose stop line is still ahead of the ego's front bumper."""
        ahead = [light for light in self.lights if light.red and light.y > self.car_y]
        return min(ahead, key=lambda light: light.y) if ahead else None

    @property
    def gap(self) -> float:
        """Metres from the ego's front bumper to the lead's rear one (:data:`FREE_GAP` once it has turned off)."""
        return self.lead.y - self.car_y if self.lead.in_lane else FREE_GAP

    @property
    def closing_speed(self) -> float:
        """How fast the gap shrinks (m/step): the motion one frame does not show (0 once the lane is free)."""
        return self.speed - self.lead.speed if self.lead.in_lane else 0.0


class CopycatDrivingEnv(gym.Env):
    """The copycat toy world as a gymnasium environment (id ``copycat_lite/CopycatDriving-v1``).

    Observation: ``(image_size, image_size, 3)`` uint8 RGB, top-down, the car at the
    bottom, the road ahead above it. Action: ``(1,)`` float32 in [-1, 1].
    ``info`` holds ``speed``, ``gap``, ``lead_speed``, ``closing_speed``, ``traffic``,
    ``outcome`` (at the end) and ``expert_action`` (what the scripted expert would do
    now); none of the speeds is in the image.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        image_size: int = 32,
        route_length: float = 160.0,
        max_steps: int = 600,
        town: str = "A",
        weather: str = "clear",
        traffic: str = "mixed",
        render_mode: str | None = None,
    ):
        if image_size < 16:
            raise ValueError(f"image_size must be at least 16 pixels, got {image_size}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for name, value, known in (("town", town, TOWNS), ("weather", weather, WEATHERS), ("traffic", traffic, TRAFFICS)):
            if value not in known:
                raise ValueError(f"unknown {name} {value!r}; the toy world's {name}s are: {', '.join(known)}")
        self.image_size = int(image_size)
        self.route_length = float(route_length)
        self.max_steps = int(max_steps)
        self.town, self.weather, self.traffic = town, weather, traffic
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.state = ToyState()
        self._setup_pixel_grid()

    # -- rendering -----------------------------------------------------------
    def _setup_pixel_grid(self) -> None:
        s = self.image_size
        town, colors = TOWNS[self.town], WEATHERS[self.weather]
        self.colors = colors
        self._metres_per_row = (VIEW_AHEAD + CAR_LENGTH) / s
        self._metres_per_col = 2 * VIEW_HALF_WIDTH / s
        rows = np.arange(s)
        cols = np.arange(s)
        # distance (relative to the car's front bumper) of each row's lower and upper edge
        self._row_lo = (s - rows - 1) * self._metres_per_row - CAR_LENGTH
        self._row_hi = self._row_lo + self._metres_per_row
        self._col_lo = cols * self._metres_per_col - VIEW_HALF_WIDTH
        self._col_hi = self._col_lo + self._metres_per_col
        centre = 0.5 * (self._col_lo + self._col_hi)
        background = np.empty((s, s, 3), np.float32)
        background[:] = colors["grass"]
        background[:, np.abs(centre) < town["sidewalk_outer"]] = colors["sidewalk"]
        background[:, np.abs(centre) < ROAD_HALF_WIDTH] = colors["road"]
        self._background = background
        self._road_columns = np.abs(centre) < ROAD_HALF_WIDTH
        self._texture_cumsum = np.zeros(2)

    def _cover_x(self, lo: float, hi: float) -> np.ndarray:
        """Fraction of each pixel column covered by the lateral interval [lo, hi]."""
        return np.clip(np.minimum(self._col_hi, hi) - np.maximum(self._col_lo, lo), 0, None) / self._metres_per_col

    def _cover_y(self, lo: float, hi: float) -> np.ndarray:
        """Fraction of each pixel row covered by the interval [lo, hi] ahead of the bumper."""
        return np.clip(np.minimum(self._row_hi, hi) - np.maximum(self._row_lo, lo), 0, None) / self._metres_per_row

    def _dash_cover(self) -> np.ndarray:
        """Anti-aliased coverage of the dashed edge lines per row, so sub-pixel motion shows."""
        period, length = TOWNS[self.town]["dash_period"], TOWNS[self.town]["dash_length"]

        def dashed_length_below(u: np.ndarray) -> np.ndarray:
            whole, rest = np.divmod(u, period)
            return whole * length + np.minimum(rest, length)

        y0 = self.state.car_y
        return (dashed_length_below(y0 + self._row_hi) - dashed_length_below(y0 + self._row_lo)) / self._metres_per_row

    def _lead_cover(self) -> np.ndarray:
        """``(H, W)`` fraction of each pixel the lead car covers (anti-aliased: a 0.2 m gap change shows)."""
        rel, x = self.state.lead.y - self.state.car_y, self.state.lead.x
        return np.outer(self._cover_y(rel, rel + CAR_LENGTH), self._cover_x(x - CAR_HALF_WIDTH, x + CAR_HALF_WIDTH))

    @staticmethod
    def _paint(image: np.ndarray, coverage: np.ndarray, color: tuple[int, int, int]) -> None:
        alpha = np.clip(coverage, 0.0, 1.0)[..., None]
        image *= 1.0 - alpha
        image += alpha * np.asarray(color, np.float32)

    def _road_texture(self) -> np.ndarray:
        """Per-row brightness of the asphalt, the exact mean of a patch texture over each row."""
        patch = TOWNS[self.town]["texture_patch"]

        def integral(u: np.ndarray) -> np.ndarray:
            return np.interp(u / patch, np.arange(len(self._texture_cumsum)), self._texture_cumsum) * patch

        y0 = self.state.car_y + CAR_LENGTH + 1.0  # texture index 0 lies behind the car's start
        return (integral(y0 + self._row_hi) - integral(y0 + self._row_lo)) / self._metres_per_row

    def _lamp_cover(self, rel: float) -> np.ndarray:
        """A light's lamp on the right kerb, just before its stop line ``rel`` metres ahead: in view whenever
        the light can turn red (the expert never reacts to a lamp the policy cannot see)."""
        return np.outer(self._cover_y(rel - LIGHT_SIZE, rel),
                        self._cover_x(ROAD_HALF_WIDTH + 0.3, ROAD_HALF_WIDTH + 0.3 + LIGHT_SIZE))

    def render_frame(self) -> np.ndarray:
        """The observation image of the current state."""
        image = self._background.copy()
        image[:, self._road_columns] += self._road_texture()[:, None, None]
        dash = self._dash_cover()
        dash_x = TOWNS[self.town]["dash_x"]
        for x in (-dash_x, dash_x):
            self._paint(image, np.outer(dash, self._cover_x(x - 0.2, x + 0.2)), self.colors["dash"])
        for light in self.state.lights:
            rel = light.y - self.state.car_y
            line = np.outer(self._cover_y(rel - STOP_LINE_WIDTH, rel), self._cover_x(-ROAD_HALF_WIDTH, ROAD_HALF_WIDTH))
            self._paint(image, line, self.colors["red" if light.red else "dash"])  # the stop line shows red too
            self._paint(image, self._lamp_cover(rel), self.colors["red" if light.red else "green"])
        self._paint(image, self._lead_cover(), self.colors["lead"])
        car = np.outer(self._cover_y(-CAR_LENGTH, 0.0), self._cover_x(-CAR_HALF_WIDTH, CAR_HALF_WIDTH))
        self._paint(image, car, self.colors["car"])
        return np.round(np.clip(image, 0, 255)).astype(np.uint8)

    def render(self):
        if self.render_mode == "rgb_array":
            return self.render_frame()
        return None

    def light_mask(self) -> np.ndarray:
        """Boolean ``(H, W)`` mask of the traffic lights' lamps."""
        mask = np.zeros((self.image_size, self.image_size), bool)
        for light in self.state.lights:
            mask |= self._lamp_cover(light.y - self.state.car_y) > 0.25
        return mask

    def lead_mask(self) -> np.ndarray:
        """Boolean ``(H, W)`` mask of the pixels the lead car covers (for attribution analyses)."""
        return self._lead_cover() > 0.25

    # -- world ---------------------------------------------------------------
    def _spawn_lead(self, traffic: str) -> LeadCar:
        rng = self.np_random
        n_stops, n_changes = LEAD_STOPS[traffic], LEAD_CHANGES[traffic]
        # events at evenly spread, jittered positions along the lead's way; their order is shuffled
        count = n_stops + n_changes
        junction = JUNCTION_AT[traffic]
        slots = np.linspace(25.0, junction - 10.0, count + 1)[:-1]
        gap = (junction - 35.0) / count
        kinds = ["stop"] * n_stops + ["change"] * n_changes
        rng.shuffle(kinds)
        events = []
        for start, kind in zip(slots, kinds):
            events.append(LeadEvent(
                y=float(start + rng.uniform(0.0, 0.6 * gap)), kind=kind,
                braking=float(rng.uniform(*LEAD_BRAKING_RANGE[traffic])),
                wait=int(rng.integers(LEAD_WAIT_RANGE[0], LEAD_WAIT_RANGE[1] + 1)),
                cruise=float(rng.uniform(*LEAD_CRUISE_RANGE)),
            ))
        cruise = float(rng.uniform(*LEAD_CRUISE_RANGE))
        start_gap = float(rng.uniform(*LEAD_START_GAP_RANGE[traffic]))
        return LeadCar(y=start_gap, speed=cruise, cruise=cruise, events=events, turn_at=junction)

    def _spawn_lights(self, traffic: str) -> list[TrafficLight]:
        rng = self.np_random
        count = LIGHTS[traffic]
        first = JUNCTION_AT[traffic] + 20.0
        slots = np.linspace(first, self.route_length - 12.0, count + 1)[:-1]
        room = (self.route_length - 12.0 - first) / count
        return [TrafficLight(y=float(start + rng.uniform(0.0, 0.5 * room)),
                             trigger=float(rng.uniform(*LIGHT_TRIGGER_RANGE)),
                             red_steps=int(rng.integers(LIGHT_RED_RANGE[0], LIGHT_RED_RANGE[1] + 1)))
                for start in slots]

    def _collided(self) -> bool:
        return self.state.lead.in_lane and self.state.gap <= 0.0

    def _info(self, outcome: str | None = None) -> dict:
        st = self.state
        return {
            "speed": st.speed,
            "car_y": st.car_y,
            "t": st.t,
            "gap": st.gap,
            "lead_speed": st.lead.speed,
            "closing_speed": st.closing_speed,
            "lead_acceleration": st.lead.acceleration,
            "traffic": st.traffic,
            "red_light": float(st.red_light_ahead() is not None),
            "red_lights_met": st.red_lights_met,
            "red_lights_run": st.red_lights_run,
            "dense": float(st.traffic == "dense"),
            "expert_action": np.array([expert_action(st)], np.float32),
            "outcome": outcome,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        traffic = self.traffic if self.traffic != "mixed" else str(rng.choice(("regular", "dense")))
        patches = rng.uniform(-1.0, 1.0, int(self.route_length + VIEW_AHEAD + 2 * CAR_LENGTH + 10))
        self._texture_cumsum = np.concatenate([[0.0], np.cumsum(TOWNS[self.town]["texture_contrast"] * patches)])
        self.state = ToyState(traffic=traffic, lead=self._spawn_lead(traffic), lights=self._spawn_lights(traffic))
        return self.render_frame(), self._info()

    def step(self, action):
        action = np.asarray(action, dtype=np.float32).reshape(-1)
        if action.shape != (1,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be one finite number in [-1, 1], got {action!r}")
        a = float(np.clip(action[0], -1.0, 1.0))
        st = self.state
        gain = THROTTLE_GAIN if a > 0 else BRAKE_GAIN
        st.speed = float(np.clip(st.speed + gain * a - DRAG * st.speed, 0.0, MAX_SPEED))
        before = st.car_y
        st.car_y += st.speed
        st.prev_action = a
        st.t += 1
        st.lead.step()
        for light in st.lights:
            was_red = light.red
            if light.red and before < light.y <= st.car_y:
                st.red_lights_run += 1
            light.step(st.car_y)
            if light.red and not was_red:
                st.red_lights_met += 1
        outcome = None
        if self._collided():
            outcome = "collision"
        elif st.red_lights_run:
            outcome = "red_light"  # the crossing traffic's turn: the toy world ends the episode there
        elif st.car_y >= self.route_length:
            outcome = "success"
        elif st.t >= self.max_steps:
            outcome = "timeout"
        reward = st.speed - (10.0 if outcome == "collision" else 0.0)
        terminated = outcome in ("collision", "red_light", "success")
        truncated = outcome == "timeout"
        return self.render_frame(), reward, terminated, truncated, self._info(outcome)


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
    return wished


def expert_action(state: ToyState) -> float:
    """The scripted expert's action: the pedal that gives the IDM's acceleration; the brake held while waiting.

    It holds the brake when (nearly) standing and not wishing to go, and at a red light
    as soon as it is slower than :data:`LIGHT_HOLD_BELOW`: it never creeps towards a red light's line.
    """
    wished = expert_acceleration(state)
    if state.speed < HOLD_BRAKE_BELOW and wished < 0.1 * IDM_ACCELERATION:
        return -1.0
    if state.speed < LIGHT_HOLD_BELOW and state.red_light_ahead() is not None:
        return -1.0
    force = wished + DRAG * state.speed  # what the engine or the brake must supply
    action = force / THROTTLE_GAIN if force > 0 else force / BRAKE_GAIN
    return float(np.clip(action, -1.0, 1.0))


class ToyExpert:
    """The scripted expert as a policy: reads the env's hidden state, never its image."""

    def __init__(self, env: CopycatDrivingEnv):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env

    def __call__(self) -> np.ndarray:
        return np.array([expert_action(self.env.state)], np.float32)
