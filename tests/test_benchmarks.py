"""The benchmarks run on today's presets (they are scripts, so nothing else imports them)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["BCSO", "BCOH", "OURS", "Keyframe"])
def test_train_speed_times_every_step_of_the_smoke_preset(name):
    train_speed = load("train_speed")
    world = train_speed.make_world("Hopper-v5", "smoke", device="cpu")
    assert world.settings.velocity_weight > 0  # the path that once broke the benchmark
    ms = train_speed.time_method(name, world, steps=2, warmup=1)
    assert ms.shape == (2,) and (ms > 0).all()
