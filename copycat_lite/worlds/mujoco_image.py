"""MuJoCo-Image: gymnasium MuJoCo tasks that an image policy sees only as rendered RGB frames.

The paper's second benchmark (Sec. 5.1, after Wen et al. 2021): Hopper, Walker2d
and HalfCheetah (and, in its appendix, Ant, Reacher and Humanoid), where the
observation ``o_t`` is a square RGB image of the robot seen by a camera that
follows it, and the demonstrations come from a TRPO expert that sees the
simulator's full state. Taught in ``notebooks/03_mujoco_image.ipynb``.

:class:`MujocoImageEnv` runs ``gym.make(task)`` inside and replaces its state
observation by a frame. The state (the vector the expert reads, plus ``qpos`` and
``qvel``) goes to ``info`` for experts and analyses; it is never part of the
observation, which is the image alone. A single frame shows the pose but not the
velocities, so, as in the toy world, a single observation is not Markov.

Rendering is headless, through :class:`FastRenderer`: one ``mujoco.Renderer`` with
shadows, reflections and the skybox switched off and no multisample anti-aliasing,
which makes a frame more than ten times cheaper on a CPU than gymnasium's default
``rgb_array`` renderer (measure it with ``python benchmarks/render_speed.py``). The background is black; the floor's
checker pattern shows near the bottom edge and scrolls as the robot moves.

``MUJOCO_GL`` (the OpenGL backend) defaults to ``egl`` and must be set before
``mujoco`` is first imported; this module sets the default itself, so import it
(or :mod:`copycat_lite.worlds`) before anything that imports ``mujoco``.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported, here or by gymnasium

from dataclasses import dataclass  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402

from .mujoco_log import make_state_env  # noqa: E402

RENDERER_VERSION = 1  # bump when the picture changes (camera, flags): it keys the demonstration cache


def gl_backend_name() -> str:
    """The OpenGL backend mujoco was (or will be) started with: ``$MUJOCO_GL``."""
    return os.environ.get("MUJOCO_GL", "")


GL_HELP = """\
MuJoCo-Image renders headless through OpenGL, chosen by the MUJOCO_GL environment variable,
which must be set before Python first imports mujoco (for example in the shell:
`export MUJOCO_GL=egl`). Backends to try:
  MUJOCO_GL=egl     GPU or CPU without a display; needs PyOpenGL (`pip install PyOpenGL`), libEGL
                    and a driver: on Debian/Ubuntu `apt install libegl1 libgl1-mesa-dri` (Mesa,
                    CPU), or the NVIDIA driver (GPU)
  MUJOCO_GL=osmesa  CPU software rendering; needs `apt install libosmesa6` and `pip install PyOpenGL`
  MUJOCO_GL=glfw    needs a display (or `xvfb-run`); `apt install libglfw3 libgl1`"""


class RenderBackendError(RuntimeError):
    """No OpenGL context could be made for headless rendering."""


try:
    import mujoco
except RuntimeError as _err:  # mujoco refuses an unknown MUJOCO_GL at import time
    raise RenderBackendError(f"mujoco could not start with MUJOCO_GL={gl_backend_name()!r} ({_err}).\n{GL_HELP}") from None


@dataclass(frozen=True)
class CameraSpec:
    """Either a camera named in the model's XML or a free camera tracking a body."""

    name: str | None = None
    lookat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distance: float = 3.0
    azimuth: float = 90.0
    elevation: float = -20.0
    track_body: int | None = None  # a body id the free camera follows, or None for a fixed camera


# The model's own "track" camera (a side view that follows the centre of mass) where
# the XML has one; Reacher's arm lies flat on a table, so it is seen from above.
TASK_CAMERAS: dict[str, CameraSpec] = {
    "Hopper-v5": CameraSpec(name="track"),
    "Walker2d-v5": CameraSpec(name="track"),
    "HalfCheetah-v5": CameraSpec(name="track"),
    "Ant-v5": CameraSpec(name="track"),
    "Humanoid-v5": CameraSpec(name="track"),
    "Reacher-v5": CameraSpec(lookat=(0.0, 0.0, 0.0), distance=0.75, azimuth=90.0, elevation=-90.0),
}

OFFSCREEN_SAMPLES = 0
_OFF_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX)


class FastRenderer:
    """Square RGB frames of a MuJoCo model, with shadows, reflections and skybox off.

    ``render(data)`` returns a new ``(size, size, 3)`` uint8 array each call.
    """

    def __init__(self, model: mujoco.MjModel, size: int, camera: CameraSpec):
        if size < 8:
            raise ValueError(f"image size must be at least 8 pixels, got {size}")
        self.size = size
        self.camera_spec = camera
        # The offscreen buffer must hold the frame (a model's default is 640x480).
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, size)
        model.vis.global_.offheight = max(model.vis.global_.offheight, size)
        # No multisample anti-aliasing: on a CPU (Mesa) it triples the cost of a frame, and at
        # 64-128 px the limbs stay clearly visible without it. Read when the context is made.
        model.vis.quality.offsamples = OFFSCREEN_SAMPLES
        try:
            self._renderer = mujoco.Renderer(model, height=size, width=size)
        except Exception as err:  # the backends fail with different exception types
            raise RenderBackendError(
                f"Could not create an OpenGL context with MUJOCO_GL={gl_backend_name() or '(unset)'} "
                f"({type(err).__name__}: {err}).\n{GL_HELP}"
            ) from None
        if camera.name is not None:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera.name) < 0:
                raise ValueError(f"the model has no camera named {camera.name!r}")
            self._camera: str | mujoco.MjvCamera = camera.name
        else:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING if camera.track_body is not None else mujoco.mjtCamera.mjCAMERA_FREE
            if camera.track_body is not None:
                cam.trackbodyid = camera.track_body
            cam.lookat[:] = camera.lookat
            cam.distance, cam.azimuth, cam.elevation = camera.distance, camera.azimuth, camera.elevation
            self._camera = cam

    def render(self, data: mujoco.MjData) -> np.ndarray:
        self._renderer.update_scene(data, camera=self._camera)
        for flag in _OFF_FLAGS:  # update_scene leaves the scene's flags to us: set them every frame
            self._renderer.scene.flags[flag] = 0
        return self._renderer.render()

    def close(self) -> None:
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None


class MujocoImageEnv(gym.Env):
    """``gym.make(task)`` observed through an RGB frame: ``Box(0, 255, (size, size, 3), uint8)``.

    Actions, rewards, terminations and time limits are the inner task's. ``info``
    carries the hidden state: ``state`` (the vector the TRPO expert reads), ``qpos``
    and ``qvel``. ``state_env`` is the inner state environment.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 125}

    def __init__(self, task: str = "Hopper-v5", image_size: int = 64, camera: CameraSpec | None = None,
                 render_mode: str | None = None, frames: bool = True, **task_kwargs):
        if task not in TASK_CAMERAS and camera is None:
            raise ValueError(f"no camera set up for {task!r}; known tasks: {', '.join(TASK_CAMERAS)} (or pass camera=)")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task = task
        self.image_size = int(image_size)
        self.render_mode = render_mode
        self.state_env = make_state_env(task, **task_kwargs)  # MuJoCo's warnings once (worlds/mujoco_log.py)
        inner = self.state_env.unwrapped
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / inner.dt))}
        self.action_space = self.state_env.action_space
        self.state_space = self.state_env.observation_space
        self.observation_space = spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        self.camera = camera or TASK_CAMERAS[task]
        # frames=False: the observation is None and no OpenGL context is made (an expert's drive on state alone)
        self.renderer = FastRenderer(inner.model, self.image_size, self.camera) if frames else None
        self._frame: np.ndarray | None = None

    # The MuJoCo data of the inner task (for analyses that need more than ``info``).
    @property
    def mj_data(self) -> mujoco.MjData:
        return self.state_env.unwrapped.data

    @property
    def mj_model(self) -> mujoco.MjModel:
        return self.state_env.unwrapped.model

    def _observe(self, state: np.ndarray, info: dict) -> tuple[np.ndarray, dict]:
        self._frame = None if self.renderer is None else self.renderer.render(self.mj_data)
        data = self.mj_data
        info = {**info, "state": np.asarray(state, np.float32).copy(),
                "qpos": data.qpos.astype(np.float32), "qvel": data.qvel.astype(np.float32)}
        return self._frame, info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        state, info = self.state_env.reset(seed=seed, options=options)
        return self._observe(state, info)

    def step(self, action):
        state, reward, terminated, truncated, info = self.state_env.step(action)
        obs, info = self._observe(state, info)
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        if self.render_mode == "rgb_array":
            return None if self._frame is None else self._frame.copy()
        return None

    def close(self):
        if self.renderer is not None:
            self.renderer.close()
        self.state_env.close()
        super().close()
