"""The copycat toy world: an ego car following a lead car through stop-and-go traffic, then alone.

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

**Where the copycat strikes: a cleared crossing** (``crossing=True``; the default world
has none, as its committed records were made without). Past the junction the lead car has
turned off and the ego drives alone. A pedestrian steps out from the right kerb and
walks slowly across; the expert stops before the crossing, holds the brake, and drives
on the moment the pedestrian has cleared its lane. Nothing in the picture marks that
moment: the pedestrian walks on a little and then stands at the far edge of the road,
and the ego has been standing for 35-80 steps. One frame says "the lane is clear, go";
a history of still frames says "I was braking, keep braking", and once the policy has
missed the moment the scene stays still for good (a timeout at a cleared crossing).
These restarts are the copycat's triggers (the restart when the lead car drives off,
and at green, are others, cued by motion or colour; see ``restart_events``).
With ``crossing_share`` below 1, only that share of the routes has a pedestrian (the
others drive the same road with an empty crossing): the episodes where history helps and
nothing invites the copycat, beside those where it does.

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
``timeout``; driving flat out ends in the lead car. ``collision`` counts the lead car
and the pedestrian alike (``info["hit"]``, a :data:`NEAREST` code, says which).

Units: metres and steps. One step moves a car its speed in metres.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .traffic import SOURCE_SHA256 as _TRAFFIC_SHA256
from .traffic import constants as _traffic_constants
from .traffic import (  # noqa: F401  (the world's constants and road users, re-exported: toy.X reads them all)
    BRAKE_GAIN, CAR_HALF_WIDTH, CAR_LENGTH, CROSSING_AFTER_JUNCTION, DENSITIES, DRAG, FREE_GAP, HOLD_BRAKE_BELOW,
    JUNCTION_AT, LEAD_BRAKING_RANGE, LEAD_CHANGES, LEAD_CRUISE_RANGE, LEAD_START_GAP_RANGE, LEAD_STOPS,
    LEAD_WAIT_RANGE, LIGHT_RED_RANGE, LIGHT_SIZE, LIGHT_TRIGGER_RANGE, LIGHTS, LIGHTS_AFTER_CROSSING, MAX_SPEED,
    NEAREST, PED_HALF_SIZE, PED_SPEED_SPREAD, PED_STAND_X, PED_START_X, PEDESTRIAN_SPEED, ROAD_HALF_WIDTH,
    ROUTE_LENGTH, ROUTE_LENGTH_WITH_CROSSING, STOP_LINE_WIDTH, THROTTLE_GAIN, TRAFFICS, VIEW_AHEAD, VIEW_HALF_WIDTH,
    LeadCar, LeadEvent, Pedestrian, ToyState, TrafficLight, expert_acceleration, expert_action, idm_acceleration,
)

_SOURCE_SHA256 = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()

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
              "car": (40, 110, 230), "lead": (235, 170, 30), "red": (235, 40, 40), "green": (40, 215, 90),
              "pedestrian": (225, 70, 210)},
    "dusk": {"grass": (45, 70, 60), "sidewalk": (115, 110, 120), "road": (42, 40, 52), "dash": (190, 185, 150),
             "car": (40, 110, 230), "lead": (235, 170, 30), "red": (165, 80, 75), "green": (95, 145, 90),
             "pedestrian": (160, 90, 160)},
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
    return {**_traffic_constants(), **constants, "source_sha256": config_sha256(_SOURCE_SHA256, _TRAFFIC_SHA256)}


def config_sha256(*digests: str) -> str:
    """One digest for the world's two source files (the drawing and the road users)."""
    return hashlib.sha256("".join(digests).encode()).hexdigest()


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
        route_length: float | None = None,
        max_steps: int = 600,
        town: str = "A",
        weather: str = "clear",
        traffic: str = "mixed",
        render_mode: str | None = None,
        crossing: bool = False,
        pedestrian_speed: float = PEDESTRIAN_SPEED,
        crossing_share: float = 1.0,
        pedestrian_size: float = 2 * PED_HALF_SIZE,
    ):
        if image_size < 16:
            raise ValueError(f"image_size must be at least 16 pixels, got {image_size}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for name, value, known in (("town", town, TOWNS), ("weather", weather, WEATHERS), ("traffic", traffic, TRAFFICS)):
            if value not in known:
                raise ValueError(f"unknown {name} {value!r}; the toy world's {name}s are: {', '.join(known)}")
        if not 0.0 < pedestrian_speed <= 2.0:
            raise ValueError(f"pedestrian_speed must be in (0, 2] m/step, got {pedestrian_speed}")
        if not 0.0 < crossing_share <= 1.0:
            raise ValueError(f"crossing_share must be in (0, 1] (the share of routes whose crossing has a "
                             f"pedestrian), got {crossing_share}")
        if not 0.0 < pedestrian_size <= 4.0:
            raise ValueError(f"pedestrian_size must be in (0, 4] m (the side of the pedestrian's square), "
                             f"got {pedestrian_size}")
        self.pedestrian_speed = float(pedestrian_speed)
        self.pedestrian_size = float(pedestrian_size)
        self.crossing_share = float(crossing_share)
        self.image_size = int(image_size)
        self.crossing = bool(crossing)
        if route_length is None:  # room for the crossing before the lights
            route_length = ROUTE_LENGTH_WITH_CROSSING if self.crossing else ROUTE_LENGTH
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

    def _pedestrian_cover(self, ped: Pedestrian) -> np.ndarray:
        rel = ped.y - self.state.car_y
        half = ped.half_size
        return np.outer(self._cover_y(rel - half, rel + half), self._cover_x(ped.x - half, ped.x + half))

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
        for ped in self.state.pedestrians:
            self._paint(image, self._pedestrian_cover(ped), self.colors["pedestrian"])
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

    def pedestrian_mask(self) -> np.ndarray:
        """Boolean ``(H, W)`` mask of the pixels a pedestrian covers."""
        mask = np.zeros((self.image_size, self.image_size), bool)
        for ped in self.state.pedestrians:
            mask |= self._pedestrian_cover(ped) > 0.25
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

    def _spawn_pedestrians(self, traffic: str) -> list[Pedestrian]:
        rng = self.np_random
        return [Pedestrian(y=float(JUNCTION_AT[traffic] + rng.uniform(*CROSSING_AFTER_JUNCTION)),
                           x=float(rng.uniform(*PED_START_X)),
                           speed=float(self.pedestrian_speed * rng.uniform(*PED_SPEED_SPREAD)),
                           half_size=self.pedestrian_size / 2)]

    def _spawn_lights(self, traffic: str, first: float) -> list[TrafficLight]:
        rng = self.np_random
        count = LIGHTS[traffic]
        slots = np.linspace(first, self.route_length - 12.0, count + 1)[:-1]
        room = (self.route_length - 12.0 - first) / count
        return [TrafficLight(y=float(start + rng.uniform(0.0, 0.5 * room)),
                             trigger=float(rng.uniform(*LIGHT_TRIGGER_RANGE)),
                             red_steps=int(rng.integers(LIGHT_RED_RANGE[0], LIGHT_RED_RANGE[1] + 1)))
                for start in slots]

    def _hit(self) -> int:
        """What the ego has run into, as a :data:`NEAREST` code: 1 the lead car, 3 a pedestrian, 0 nothing."""
        st = self.state
        if st.lead.in_lane and st.gap <= 0.0:
            return 1
        for ped in st.pedestrians:
            rel = ped.y - st.car_y
            half = ped.half_size
            if -CAR_LENGTH - half < rel < half and abs(ped.x) < CAR_HALF_WIDTH + half:
                return 3
        return 0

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
            "crossing": float(st.crossing_ahead() is not None),
            "nearest": float(st.nearest()),
            "dense": float(st.traffic == "dense"),
            "expert_action": np.array([expert_action(st)], np.float32),
            "outcome": outcome,
            "hit": float(self._hit()),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        traffic = self.traffic if self.traffic != "mixed" else str(rng.choice(("regular", "dense")))
        patches = rng.uniform(-1.0, 1.0, int(self.route_length + VIEW_AHEAD + 2 * CAR_LENGTH + 10))
        self._texture_cumsum = np.concatenate([[0.0], np.cumsum(TOWNS[self.town]["texture_contrast"] * patches)])
        lead = self._spawn_lead(traffic)  # the draws in this order: a world without crossing is the one before it
        pedestrians = self._spawn_pedestrians(traffic) if self.crossing else []
        lights_from = (max(ped.y for ped in pedestrians) + LIGHTS_AFTER_CROSSING if pedestrians
                       else JUNCTION_AT[traffic] + 20.0)
        self.state = ToyState(traffic=traffic, lead=lead, pedestrians=pedestrians,
                              lights=self._spawn_lights(traffic, first=lights_from))
        if pedestrians and self.crossing_share < 1.0 and rng.uniform() >= self.crossing_share:
            # no one crosses on this route; drawn last, so that the route is the one of every route's crossing
            self.state.pedestrians = []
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
        for ped in st.pedestrians:
            ped.step(st.car_y, lane_free=not st.lead.in_lane)
        for light in st.lights:
            was_red = light.red
            if light.red and before < light.y <= st.car_y:
                st.red_lights_run += 1
            light.step(st.car_y)
            if light.red and not was_red:
                st.red_lights_met += 1
        outcome = None
        if self._hit():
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


class ToyExpert:
    """The scripted expert as a policy: reads the env's hidden state, never its image."""

    def __init__(self, env: CopycatDrivingEnv):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env

    def __call__(self) -> np.ndarray:
        return np.array([expert_action(self.env.state)], np.float32)
