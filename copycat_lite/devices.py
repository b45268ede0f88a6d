"""Where runs execute and in what precision: the presets' ``device`` and ``precision`` settings, resolved.

* ``device``: ``"auto"`` is CUDA when a GPU is visible, else the CPU; ``"cpu"``, ``"cuda"`` or
  ``"cuda:N"`` name one. Asking for CUDA on a machine without it is one clear error.
* ``precision``: ``"fp32"``, ``"bf16"`` (bfloat16 autocast around the forward and backward
  passes, the convolutions' weights in channels-last memory format; weights and optimiser
  state stay fp32), or ``"auto"``: bf16 on CUDA and on a CPU with native bf16 arithmetic
  (AMX-BF16 or AVX512-BF16, :func:`cpu_has_bf16`), fp32 on other CPUs. Measured on this
  project's CPU: a lite training step 1.4-2.1x faster (benchmarks/train_speed.py, two runs), validation MSE within seed spread of
  fp32 (``data/results/lite-recipe1/*+precision=bf16``).

Records name the device and precision a run resolved to, on the machine that ran it.
"""

from __future__ import annotations

import contextlib

import torch

PRECISIONS = ("auto", "fp32", "bf16")


class DeviceError(ValueError):
    """A device or precision that this machine cannot give."""


def resolve_device(name: str = "auto", available: bool = True) -> torch.device:
    """``"auto"`` -> ``cuda`` if available else ``cpu``; an explicit name is checked.

    ``available=False`` checks the name only (a cluster's head may lack the workers' GPUs).
    """
    name = str(name).strip().lower()
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError):
        raise DeviceError(f"unknown device {name!r}; use auto, cpu, cuda or cuda:N") from None
    if device.type not in ("cpu", "cuda"):
        raise DeviceError(f"device {name!r} is not supported; use auto, cpu, cuda or cuda:N")
    if device.type == "cuda" and available:
        if not torch.cuda.is_available():
            raise DeviceError(f"device {name!r} asked for, but this machine has no CUDA GPU; use device=auto or cpu")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise DeviceError(f"device {name!r} asked for, but this machine has {torch.cuda.device_count()} GPU(s)")
    return device


def resolve_precision(precision: str, device: torch.device) -> str:
    """``"auto"`` -> ``"bf16"`` on CUDA and on a CPU with native bf16, else ``"fp32"``; the others as they are."""
    if precision not in PRECISIONS:
        raise DeviceError(f"unknown precision {precision!r}; use one of {', '.join(PRECISIONS)}")
    if precision == "auto":
        return "bf16" if device.type == "cuda" or (device.type == "cpu" and cpu_has_bf16()) else "fp32"
    return precision


def _cpuinfo() -> str:
    """``/proc/cpuinfo``, or "" where there is none (not Linux)."""
    try:
        with open("/proc/cpuinfo") as handle:
            return handle.read()
    except OSError:
        return ""


VECTOR_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_tile", "amx_bf16")


def cpu_vector_flags() -> list[str]:
    """The vector-unit flags of this CPU that change how a training step rounds (``/proc/cpuinfo``), in
    :data:`VECTOR_FLAGS` order: two CPUs of one model name can differ here (an "AMD EPYC" with AVX2 only, or with
    AVX-512), and a run re-made on the same flags gives the same metrics."""
    present = set(_cpuinfo().split())
    return [flag for flag in VECTOR_FLAGS if flag in present]


def widest_vector_flag(flags) -> str | None:
    """The widest vector unit of :func:`cpu_vector_flags`'s list (``avx2``, ``avx512f``, ``avx512_bf16``,
    ``amx_bf16``, ...; FMA comes with AVX2 and names no kind of its own): a CPU's kind in a word."""
    named = [flag for flag in flags if flag != "fma"]
    return named[-1] if named else None


def cpu_kind(machine) -> str:
    """A record's machine (:func:`copycat_lite.records.machine_description`) as its CPU kind in words: the model
    and the widest vector unit, ``AMD EPYC (avx512_bf16)``; the names the project's reports and kept
    benchmarks file timings and reproductions under."""
    machine = machine or {}
    flags = machine.get("cpu_flags")
    widest = widest_vector_flag(flags) if flags is not None else None
    return f"{machine.get('cpu_model') or 'CPU not recorded'} ({widest or 'vector flags unknown'})"


def cpu_has_bf16() -> bool:
    """Whether this CPU does bf16 arithmetic natively (AMX-BF16 or AVX512-BF16, from ``/proc/cpuinfo``)."""
    flags = _cpuinfo()
    return "amx_bf16" in flags or "avx512_bf16" in flags


def cpu_model() -> str | None:
    """The CPU's model name (``/proc/cpuinfo``), else ``platform.processor()``, else None.

    Machines of one name differ: the project's 2-core VM has come with a CPU that has AMX-BF16
    (the records made there train in bf16) and with an "AMD EPYC" with AVX2 only, where
    ``precision="auto"`` resolves to fp32 and a lite training step took about 3x longer.
    """
    import platform

    for line in _cpuinfo().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or None


def prepare_model(model: torch.nn.Module, precision: str) -> torch.nn.Module:
    """The model as ``precision`` trains it fastest: channels-last convolution weights for bf16."""
    return model.to(memory_format=torch.channels_last) if precision == "bf16" else model


def autocast(precision: str, device: torch.device | str):
    """A context that runs the enclosed forward (and backward) passes in ``precision`` on ``device``."""
    device = torch.device(device)
    if precision == "bf16":
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def describe(device: torch.device) -> str:
    """The device in words, for records: ``cpu`` or ``cuda:0 (NVIDIA H100 80GB HBM3)``."""
    if device.type == "cuda":
        index = device.index if device.index is not None else torch.cuda.current_device()
        return f"cuda:{index} ({torch.cuda.get_device_name(index)})"
    return "cpu"
