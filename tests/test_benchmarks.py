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


CI_OUTPUT = """ci phase: install took 35 s
============================= slowest 10 durations =============================
...
================= 640 passed, 2 warnings in 217.12s (0:03:37) ==================
ci phase: tests took 219 s
"""


def test_ci_time_reads_the_phases_and_counts_ci_prints():
    ci_time = load("ci_time")
    assert ci_time.parse_ci_output(CI_OUTPUT) == {"phases": {"install": 35, "tests": 219},
                                                  "counts": {"passed": 640, "warnings": 2}}
    assert ci_time.parse_ci_output("no CI here") == {"phases": {}, "counts": {}}


def test_the_ci_table_lists_each_cpu_kind_newest_first(tmp_path):
    from copycat_lite.reports import costs, findings

    machine = {"cpu_model": "AMD EPYC", "cpu_flags": ["avx2"], "cpu_count": 2}
    entry = {"started": "2026-12-25T10:00:00+00:00", "git_commit": "abcdef123", "machine": machine,
             "busy_processes_at_start": 0, "phases": {"install": 35, "tests": 219},
             "counts": {"passed": 640}, "wall_s": 255.0, "returncode": 0}
    older = {**entry, "started": "2026-12-21T10:00:00+00:00", "machine": {**machine, "cpu_model": "Intel Xeon"}}
    path = tmp_path / "ci.json"
    path.write_text(__import__("json").dumps({"AMD EPYC (avx2)": entry, "Intel Xeon (avx2)": older}))
    lines = costs.format_ci_times(costs.read_ci_times(path)).splitlines()
    assert lines[2] == "| AMD EPYC (avx2), 2 cores | 2026-12-25 | abcdef1 | 640 passed | 35 s | 3.6 min | 4.2 min | 0 |"
    assert lines[3].startswith("| Intel Xeon (avx2), 2 cores | 2026-12-21 |")
    assert costs.format_ci_times({}).startswith("_not measured yet")
    assert findings.GENERATED_BLOCKS[-1][0] == "ci-times"
