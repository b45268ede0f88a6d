"""The copycat toy world: an ego car, a road, and pedestrians who cross it.

After the paper's Fig. 2 (taught in ``notebooks/01_copycat_toy.ipynb``). The agent
sees a small top-down image of the road ahead; its own speed is *not* drawn, so a
single frame is not Markov: speed (and the way a pedestrian is walking) can only
be read from a history of frames. The action is one number in [-1, 1]: throttle
when positive, brake when negative.

The scripted expert is a speed controller that reads the hidden state. It drives
at the episode's cruise speed (drawn per episode, never drawn in the image), and
for a crossing pedestrian ahead it lowers its target speed along a comfortable
braking curve ``v_allow(d) = sqrt(2 b (d - d_stop))``, holds the brake while
waiting, and drives on once the pedestrian has passed the car's lane. Its action
is a function of the current state alone (speed, cruise speed, pedestrians), and
it changes smoothly because the state does, so the previous action predicts the
next one well almost everywhere: the shortcut behind the copycat problem. The two
places where the shortcut is wrong are exactly where it matters: when a
pedestrian steps out (the copycat drives on) and when the road clears (the
copycat stays put).

Episodes end as in CARLA NoCrash: ``success`` (end of the route reached),
``collision`` (a pedestrian hit), or ``timeout`` (time limit reached).

Units: metres and steps. One step moves the car ``v`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

# --- dynamics ---------------------------------------------------------------
THROTTLE_GAIN = 0.08  # m/step^2 per unit of positive action
BRAKE_GAIN = 0.16  # m/step^2 per unit of negative action
DRAG = 0.04  # fraction of speed lost per step
MAX_SPEED = 2.0  # m/step
CRUISE_SPEED_RANGE = (0.5, 1.5)  # m/step, drawn per episode; hidden from the image

# --- geometry (metres) ------------------------------------------------------
ROAD_HALF_WIDTH = 4.0
SIDEWALK_OUTER = 6.0
VIEW_HALF_WIDTH = 8.0
CAR_HALF_WIDTH = 1.0
CAR_LENGTH = 3.0
PED_HALF_SIZE = 0.5
VIEW_AHEAD = 29.0  # metres visible beyond the car's front bumper (at 32 px: 1 m per row)
DASH_PERIOD = 6.0
DASH_LENGTH = 3.0
DASH_X = 3.6  # lateral position of the dashed edge lines
ROAD_TEXTURE_CONTRAST = 18.0  # grey levels of the worn asphalt's patches: motion shows all over the road

# --- expert -----------------------------------------------------------------
EXPERT_SPEED_GAIN = 0.3  # desired acceleration per m/step of speed error
EXPERT_DECELERATION = 0.035  # b of the braking curve, m/step^2: it brakes early and gently
STOP_GAP = 2.5  # d_stop: the expert stops this far before a crossing pedestrian
CLEAR_MARGIN = 0.8  # a pedestrian is clear once it is this far past the car's side
PED_SPEED_RANGE = (0.1, 0.2)  # m/step while crossing: a crossing takes 35-70 steps
CROSSING_SIDES = (1,)  # sides pedestrians start from (+1: right); (-1, 1) makes a harder world
TRIGGER_DISTANCE_RANGE = (12.0, 20.0)  # a pedestrian starts crossing when the car is this close
STAND_AT = 3.0  # after crossing, a pedestrian stands at the far edge of the road (out of the car's way)

COLORS = {
    "grass": (70, 125, 70),
    "sidewalk": (165, 165, 160),
    "road": (60, 60, 66),
    "dash": (235, 235, 235),
    "car": (40, 110, 230),
    "pedestrian": (230, 50, 40),
}


def world_constants() -> dict:
    """Every constant that shapes the world (part of the demonstrations' cache key)."""
    return {k: v for k, v in globals().items() if k.isupper() and isinstance(v, (int, float, tuple, dict))}


@dataclass
class Pedestrian:
    """A pedestrian who waits on one sidewalk and crosses when the car comes near."""

    y: float  # position along the route (m)
    x: float  # lateral position (m), 0 is the car's lane centre
    side: int  # +1 starts on the right, -1 on the left; walks towards -side
    speed: float  # m/step while crossing
    trigger_distance: float  # starts crossing once the car's front is this close
    crosses: bool = True  # a pedestrian who never crosses is scenery
    walking: bool = False
    done: bool = False

    def blocking(self, car_y: float) -> bool:
        """True while the pedestrian is crossing and has not yet cleared the car's lane."""
        if not (self.walking and self.crosses) or self.done:
            return False
        ahead = self.y - car_y > -CAR_LENGTH
        not_past = self.side * self.x > -(CAR_HALF_WIDTH + PED_HALF_SIZE + CLEAR_MARGIN)
        return ahead and not_past


@dataclass
class ToyState:
    """The hidden state: everything the expert and the analyses see, the image policy never."""

    t: int = 0
    car_y: float = 0.0
    speed: float = 0.0
    prev_action: float = 0.0
    cruise_speed: float = 1.0
    pedestrians: list[Pedestrian] = field(default_factory=list)


class CopycatDrivingEnv(gym.Env):
    """The copycat toy world as a gymnasium environment (id ``copycat_lite/CopycatDriving-v0``).

    Observation: ``(image_size, image_size, 3)`` uint8 RGB, top-down, the car at the
    bottom, the road ahead above it. Action: ``(1,)`` float32 in [-1, 1].
    ``info`` holds ``speed``, ``outcome`` (at the end), ``expert_action`` (what the
    scripted expert would do now) and the car's position; none of it is in the image.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        image_size: int = 32,
        route_length: float = 160.0,
        max_steps: int = 450,
        max_pedestrians: int = 3,
        render_mode: str | None = None,
    ):
        if image_size < 16:
            raise ValueError(f"image_size must be at least 16 pixels, got {image_size}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.image_size = int(image_size)
        self.route_length = float(route_length)
        self.max_steps = int(max_steps)
        self.max_pedestrians = int(max_pedestrians)
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.state = ToyState()
        self._setup_pixel_grid()

    # -- rendering -----------------------------------------------------------
    def _setup_pixel_grid(self) -> None:
        s = self.image_size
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
        background[:] = COLORS["grass"]
        background[:, np.abs(centre) < SIDEWALK_OUTER] = COLORS["sidewalk"]
        background[:, np.abs(centre) < ROAD_HALF_WIDTH] = COLORS["road"]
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

        def dashed_length_below(u: np.ndarray) -> np.ndarray:
            whole, rest = np.divmod(u, DASH_PERIOD)
            return whole * DASH_LENGTH + np.minimum(rest, DASH_LENGTH)

        y0 = self.state.car_y
        return (dashed_length_below(y0 + self._row_hi) - dashed_length_below(y0 + self._row_lo)) / self._metres_per_row

    def _pedestrian_cover(self, ped: "Pedestrian") -> np.ndarray:
        """``(H, W)`` fraction of each pixel that a pedestrian covers."""
        rel = ped.y - self.state.car_y
        return np.outer(
            self._cover_y(rel - PED_HALF_SIZE, rel + PED_HALF_SIZE),
            self._cover_x(ped.x - PED_HALF_SIZE, ped.x + PED_HALF_SIZE),
        )

    @staticmethod
    def _paint(image: np.ndarray, coverage: np.ndarray, color: tuple[int, int, int]) -> None:
        alpha = np.clip(coverage, 0.0, 1.0)[..., None]
        image *= 1.0 - alpha
        image += alpha * np.asarray(color, np.float32)

    def _road_texture(self) -> np.ndarray:
        """Per-row brightness of the asphalt, the exact mean of a 1 m patch texture over each row."""
        def integral(u: np.ndarray) -> np.ndarray:
            return np.interp(u, np.arange(len(self._texture_cumsum)), self._texture_cumsum)

        y0 = self.state.car_y + CAR_LENGTH + 1.0  # texture index 0 lies behind the car's start
        return (integral(y0 + self._row_hi) - integral(y0 + self._row_lo)) / self._metres_per_row

    def render_frame(self) -> np.ndarray:
        """The observation image of the current state."""
        image = self._background.copy()
        image[:, self._road_columns] += self._road_texture()[:, None, None]
        dash = self._dash_cover()
        for x in (-DASH_X, DASH_X):
            self._paint(image, np.outer(dash, self._cover_x(x - 0.2, x + 0.2)), COLORS["dash"])
        for ped in self.state.pedestrians:
            cover = self._pedestrian_cover(ped)
            if cover.any():
                self._paint(image, cover, COLORS["pedestrian"])
        car = np.outer(self._cover_y(-CAR_LENGTH, 0.0), self._cover_x(-CAR_HALF_WIDTH, CAR_HALF_WIDTH))
        self._paint(image, car, COLORS["car"])
        return np.round(image).astype(np.uint8)

    def render(self):
        if self.render_mode == "rgb_array":
            return self.render_frame()
        return None

    def pedestrian_mask(self) -> np.ndarray:
        """Boolean ``(H, W)`` mask of the pixels a pedestrian covers (for attribution analyses)."""
        mask = np.zeros((self.image_size, self.image_size), bool)
        for ped in self.state.pedestrians:
            mask |= self._pedestrian_cover(ped) > 0.25
        return mask

    # -- world ---------------------------------------------------------------
    def _spawn_pedestrians(self) -> list[Pedestrian]:
        rng = self.np_random
        count = int(rng.integers(1, self.max_pedestrians + 1))
        # evenly spread slots along the route, jittered, so that crossings never overlap
        first, last = 40.0, self.route_length - 20.0
        slots = np.linspace(first, last, count + 1)[:-1] if count > 1 else np.array([first])
        gap = (last - first) / count
        pedestrians = []
        for start in slots:
            side = int(rng.choice(CROSSING_SIDES))
            pedestrians.append(
                Pedestrian(
                    y=float(start + rng.uniform(0.0, 0.5 * gap)),
                    x=float(side * rng.uniform(4.6, 5.6)),
                    side=side,
                    speed=float(rng.uniform(*PED_SPEED_RANGE)),
                    trigger_distance=float(rng.uniform(*TRIGGER_DISTANCE_RANGE)),
                    crosses=bool(rng.random() < 0.85),
                )
            )
        return pedestrians

    def _move_pedestrians(self) -> None:
        for ped in self.state.pedestrians:
            if ped.done or not ped.crosses:
                continue
            if not ped.walking and ped.y - self.state.car_y < ped.trigger_distance:
                ped.walking = True
            if ped.walking:
                ped.x -= ped.side * ped.speed
                if ped.side * ped.x < -STAND_AT:
                    ped.walking, ped.done = False, True

    def _collided(self) -> bool:
        for ped in self.state.pedestrians:
            rel = ped.y - self.state.car_y
            if -CAR_LENGTH - PED_HALF_SIZE < rel < PED_HALF_SIZE and abs(ped.x) < CAR_HALF_WIDTH + PED_HALF_SIZE:
                return True
        return False

    def _info(self, outcome: str | None = None) -> dict:
        return {
            "speed": self.state.speed,
            "car_y": self.state.car_y,
            "t": self.state.t,
            "expert_action": np.array([expert_action(self.state)], np.float32),
            "cruise_speed": self.state.cruise_speed,
            "target_speed": expert_target_speed(self.state),
            "outcome": outcome,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        cruise = float(self.np_random.uniform(*CRUISE_SPEED_RANGE))
        patches = self.np_random.uniform(-1.0, 1.0, int(self.route_length + VIEW_AHEAD + 2 * CAR_LENGTH + 10))
        self._texture_cumsum = np.concatenate([[0.0], np.cumsum(ROAD_TEXTURE_CONTRAST * patches)])
        self.state = ToyState(cruise_speed=cruise, pedestrians=self._spawn_pedestrians())
        return self.render_frame(), self._info()

    def step(self, action):
        action = np.asarray(action, dtype=np.float32).reshape(-1)
        if action.shape != (1,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be one finite number in [-1, 1], got {action!r}")
        a = float(np.clip(action[0], -1.0, 1.0))
        st = self.state
        gain = THROTTLE_GAIN if a > 0 else BRAKE_GAIN
        st.speed = float(np.clip(st.speed + gain * a - DRAG * st.speed, 0.0, MAX_SPEED))
        st.car_y += st.speed
        st.prev_action = a
        st.t += 1
        self._move_pedestrians()
        outcome = None
        if self._collided():
            outcome = "collision"
        elif st.car_y >= self.route_length:
            outcome = "success"
        elif st.t >= self.max_steps:
            outcome = "timeout"
        reward = st.speed - (10.0 if outcome == "collision" else 0.0)
        terminated = outcome in ("collision", "success")
        truncated = outcome == "timeout"
        return self.render_frame(), reward, terminated, truncated, self._info(outcome)


def expert_target_speed(state: ToyState) -> float:
    """The speed the expert wants now: its cruise speed, capped by every crossing pedestrian ahead."""
    target = state.cruise_speed
    for ped in state.pedestrians:
        if ped.blocking(state.car_y):
            room = max(ped.y - state.car_y - STOP_GAP, 0.0)
            target = min(target, float(np.sqrt(2.0 * EXPERT_DECELERATION * room)))
    return target


def expert_action(state: ToyState) -> float:
    """The scripted expert's action: track the target speed, hold the brake when it is (nearly) zero."""
    target = expert_target_speed(state)
    if target < 0.05:
        return -1.0
    wanted_acceleration = EXPERT_SPEED_GAIN * (target - state.speed)
    force = wanted_acceleration + DRAG * state.speed  # what the engine or the brake must supply
    action = force / THROTTLE_GAIN if force > 0 else force / BRAKE_GAIN
    return float(np.clip(action, -1.0, 1.0))


class ToyExpert:
    """The scripted expert as a policy: reads the env's hidden state, never its image."""

    def __init__(self, env: CopycatDrivingEnv):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env

    def __call__(self) -> np.ndarray:
        return np.array([expert_action(self.env.state)], np.float32)
