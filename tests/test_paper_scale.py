"""The paper's scale: the ResNet18 backbone, devices and precision, and the Ray executor."""

import dataclasses

import pytest
import torch
from torch import nn

from copycat_lite.devices import DeviceError, autocast, cpu_has_bf16, resolve_device, resolve_precision
from copycat_lite.experiments.executors import LocalExecutor
from copycat_lite.experiments.runner import TIMING_KEYS, sweep
from copycat_lite.experiments.worlds import ToyWorld, make_world
from copycat_lite.methods import METHODS
from copycat_lite.methods.networks import BasicBlock, ConvEncoder, ResNet18Encoder, make_encoder
from copycat_lite.presets import get_preset
from copycat_lite.records import load_records


# -- the backbone ---------------------------------------------------------------------

def test_resnet18_has_the_standard_layout_and_parameter_count():
    encoder = ResNet18Encoder(in_channels=3, image_size=224, feature_dim=1000)
    stages = [encoder.layer1, encoder.layer2, encoder.layer3, encoder.layer4]
    assert [len(stage) for stage in stages] == [2, 2, 2, 2]  # two basic blocks per stage
    assert all(isinstance(block, BasicBlock) for stage in stages for block in stage)
    assert [stage[0].conv1.out_channels for stage in stages] == [64, 128, 256, 512]
    assert [stage[0].conv1.stride[0] for stage in stages] == [1, 2, 2, 2]
    assert encoder.stem[0].kernel_size == (7, 7) and encoder.stem[0].stride == (2, 2)
    encoder.fc = nn.Linear(512, 1000)  # torchvision's classifier, to compare counts
    assert sum(p.numel() for p in encoder.parameters()) == 11_689_512  # torchvision.models.resnet18()


def test_resnet18_maps_stacked_frames_to_the_feature_and_halves_five_times():
    encoder = ResNet18Encoder(in_channels=6, image_size=64, feature_dim=300)
    seen = []
    encoder.layer4.register_forward_hook(lambda m, i, o: seen.append(o.shape))
    out = encoder(torch.rand(2, 6, 64, 64))
    assert out.shape == (2, 300) and (out >= 0).all()
    assert seen[0] == (2, 512, 2, 2)  # 64 / 32
    with pytest.raises(ValueError, match="at least 32 px"):
        ResNet18Encoder(3, 16, 8)
    with pytest.raises(ValueError, match="expected frames of shape"):
        encoder(torch.rand(2, 3, 64, 64))


def test_every_method_builds_its_streams_through_the_presets_backbone():
    paper = make_world("Hopper-v5", "paper")
    lite = make_world("Hopper-v5", "lite")
    assert paper.settings.backbone == "resnet18" and lite.settings.backbone == "cnn"
    for name in METHODS:
        for world, kind in ((paper, ResNet18Encoder), (lite, ConvEncoder)):
            model = world.build_method(name)
            encoders = [m for m in model.modules() if isinstance(m, (ResNet18Encoder, ConvEncoder))]
            assert encoders and all(isinstance(e, kind) for e in encoders), (name, world.preset)
    with pytest.raises(ValueError, match="unknown backbone"):
        make_encoder("vit", 3, 32, 8)


def test_a_resnet18_method_trains_a_step_and_grad_cam_reads_its_last_stage(make_batch):
    from copycat_lite.analysis.attention import gradcam_layers, method_grad_cam

    from copycat_lite.methods import ResidualActionPrediction

    model = ResidualActionPrediction(history_frames=2, action_dim=3, image_size=32, feature_dim=16, backbone="resnet18")
    batch = make_batch(b=4, k=2, a=3, image_size=32)
    optimizer = model.configure_optimizer(1e-3)
    logs = model.train_step(batch, optimizer)
    assert set(logs) >= {"action_mse", "residual_mse"}
    assert gradcam_layers(model)["policy"] is model.policy_encoder.layer4
    maps = method_grad_cam(model.eval(), batch.history, score="norm", stream="policy")
    assert maps.shape == (4, 32, 32)


# -- devices and precision ---------------------------------------------------------------

def test_devices_resolve_or_fail_with_one_clear_error():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(DeviceError, match="unknown device"):
        resolve_device("tpu0")
    with pytest.raises(DeviceError, match="not supported"):
        resolve_device("mps")
    if not torch.cuda.is_available():
        with pytest.raises(DeviceError, match="no CUDA GPU"):
            resolve_device("cuda")
        assert resolve_device("cuda", available=False).type == "cuda"  # a cluster's head may lack the GPUs
    assert resolve_precision("auto", torch.device("cpu")) == ("bf16" if cpu_has_bf16() else "fp32")
    assert resolve_precision("auto", torch.device("cuda")) == "bf16"
    with pytest.raises(DeviceError, match="unknown precision"):
        resolve_precision("fp8", torch.device("cpu"))
    with pytest.raises(ValueError, match="unknown device"):
        make_world("toy", "smoke", device="gpu please")


def test_bf16_autocast_runs_a_training_step_on_the_cpu(make_batch):
    from copycat_lite.methods import BCOH

    model = BCOH(history_frames=3, action_dim=2, image_size=16, feature_dim=8)
    batch = make_batch()
    with autocast("bf16", "cpu"):
        assert model(batch.history).dtype == torch.bfloat16
        logs = model.train_step(batch, model.configure_optimizer(1e-3))
    assert all(p.dtype == torch.float32 for p in model.parameters()) and logs["action_mse"] > 0
    assert model.act(batch.history).dtype.name == "float32"


def test_records_name_the_device_precision_and_backbone(tmp_path, monkeypatch):
    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    settings = dataclasses.replace(get_preset("smoke").toy, iterations=10, eval_every=5, eval_episodes=1, seeds=(0,))
    world = ToyWorld(name="toy", preset="smoke", settings=settings)
    sweep([world], ("BCSO",), executor=LocalExecutor(1), results_root=tmp_path / "r", progress=False)
    (record,) = load_records("smoke", "toy", root=tmp_path / "r")
    assert record["config"]["device"] == "cpu" and record["config"]["precision"] == "fp32"
    assert record["config"]["toy"]["backbone"] == "cnn"
    # sweep --precision: the machine's choice, recorded, in the grid's own folder (not a variant's)
    bf16 = dataclasses.replace(world, machine_precision="bf16")
    sweep([bf16], ("BCSO",), executor=LocalExecutor(1), results_root=tmp_path / "b", progress=False)
    (record,) = load_records("smoke", "toy", root=tmp_path / "b")
    assert record["config"]["precision"] == "bf16" and record["world"] == "toy"
    assert record["config"]["toy"]["precision"] == settings.precision  # the preset's own setting, unchanged


# -- the Ray executor ---------------------------------------------------------------------

def test_the_smoke_grid_through_ray_gives_the_local_executors_records(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    from copycat_lite.experiments.executors import RayExecutor

    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    worlds = [make_world("toy", "smoke"), make_world("Hopper-v5", "smoke")]
    # one method of each way a run trains: one frame (BCSO), two streams and a residual (OURS), an oracle that
    # rolls out and asks the expert in its worker (DAgger); every method through local workers is
    # tests/test_mujoco_runs.py's, so the executors need not both train all seven
    methods = ("BCSO", "OURS", "DAgger")
    assert set(methods) <= set(METHODS)
    # one seed of each world: the seeds are the runner's to spread (tests/test_runner.py), not the executor's
    local = sweep(worlds, methods, seeds=[0], executor=LocalExecutor(2), results_root=tmp_path / "local",
                  progress=False)
    ray = sweep(worlds, methods, seeds=[0], executor=RayExecutor(num_cpus=2), results_root=tmp_path / "ray",
                progress=False)
    assert len(ray) == len(local) == len(methods) * 2
    for world in ("toy", "Hopper-v5"):
        by_local = {(r["method"], r["seed"]): r["metrics"] for r in load_records("smoke", world, root=tmp_path / "local")}
        by_ray = {(r["method"], r["seed"]): r["metrics"] for r in load_records("smoke", world, root=tmp_path / "ray")}
        assert set(by_ray) == set(by_local)
        for key, metrics in by_ray.items():
            differ = {k for k in set(metrics) | set(by_local[key]) if k not in TIMING_KEYS
                      and metrics.get(k) != by_local[key].get(k)}
            assert not differ, (world, key, differ)
    # records are the source of truth: a second Ray sweep finds everything recorded and runs nothing
    assert sweep(worlds, methods, seeds=[0], executor=RayExecutor(num_cpus=2), results_root=tmp_path / "ray",
                 progress=False) == []


RAY_SWEEP = """
import sys
from dataclasses import replace
from copycat_lite import presets
from copycat_lite.experiments.executors import RayExecutor, interrupt_on_sigterm
from copycat_lite.experiments.runner import sweep
from copycat_lite.experiments.worlds import make_world
smoke = presets.PRESETS["smoke"]
presets.PRESETS["smoke"] = replace(smoke, mujoco=replace(smoke.mujoco, iterations=100000, eval_every=5,
                                                         early_stop_patience=10**6))
interrupt_on_sigterm()
sweep([make_world("Hopper-v5", "smoke")], ("BCSO", "BCOH", "HD"), seeds=[0], executor=RayExecutor(num_cpus=2),
      results_root=sys.argv[1], progress=False)
"""


def test_a_stopped_ray_sweep_cancels_its_runs_and_they_keep_their_checkpoints(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    import os
    import signal
    import subprocess
    import sys
    import time

    from copycat_lite.data.collect import mujoco_demonstrations
    from copycat_lite.experiments.runner import checkpoint_path

    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    mujoco_demonstrations("Hopper-v5", get_preset("smoke").mujoco, progress=False, verbose=False)
    driver = subprocess.Popen([sys.executable, "-c", RAY_SWEEP, str(tmp_path / "r")], env=os.environ.copy())
    paths = {m: checkpoint_path("smoke", "Hopper-v5", m, 0) for m in ("BCSO", "BCOH", "HD")}
    deadline = time.time() + 180
    while sum(p.exists() for p in paths.values()) < 2 and time.time() < deadline:
        time.sleep(0.5)
    assert sum(p.exists() for p in paths.values()) == 2, "two runs should be training (two CPUs), one queued"
    driver.send_signal(signal.SIGTERM)
    assert driver.wait(timeout=120) != 0
    assert not list((tmp_path / "r").rglob("*.json"))  # nothing finished, nothing recorded
    started = [p for p in paths.values() if p.exists()]
    assert len(started) == 2  # the queued run never started
    for path in started:
        saved = torch.load(path, weights_only=False)
        assert saved["result"]["iterations"] > 0 and not saved["finished"]


def test_bf16_runs_are_deterministic_on_one_machine_and_train_channels_last(tmp_path, monkeypatch):
    from copycat_lite.experiments.runner import run_one

    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    settings = dataclasses.replace(get_preset("smoke").toy, iterations=20, eval_every=10, eval_episodes=2,
                                   precision="bf16")
    world = ToyWorld(name="toy", preset="smoke", settings=settings)
    assert world.precision == "bf16"
    model = world.build_method("BCOH")
    assert model.encoder.conv[0].weight.is_contiguous(memory_format=torch.channels_last)
    data = world.demonstrations(progress=False, verbose=False)
    first, second = (run_one(world, "OURS", 0, data, progress=False) for _ in range(2))
    assert first.precision == "bf16"
    assert {k: v for k, v in first.metrics.items() if k not in TIMING_KEYS} == {
        k: v for k, v in second.metrics.items() if k not in TIMING_KEYS}
