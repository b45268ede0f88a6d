"""The lessons' exercise checks: they test the student's code, not the package's.

A check cell after an exercise calls one ``check_*`` function below with the student's
function. Every check is built from the same three parts (Spinning Up's exercise checks
and nbgrader's hidden tests are the models):

* **hidden references**: the right answer is computed here, in plain torch and numpy,
  written independently of the package's own version of the step (the package's would
  hand the student the function to call). A reference refuses to run while the student's
  code runs, so it cannot be borrowed either;
* **random cases**: batch sizes, history lengths ``K``, channels, image and action sizes
  are drawn afresh on every run from a generator without a fixed seed, several cases per
  check, and each size takes at least two different values (:func:`sizes`): an answer
  with a number written in where the input's own size belongs fails on every run;
* **the package's step switched off**: while the student's function runs, the package
  callables that would do the exercise's work raise :class:`ForbiddenCall`
  (:func:`forbidden`), wherever they are reached from: the module that defines them,
  every ``copycat_lite`` module that imported them, and the notebook's own names.

A failed check raises :class:`CheckFailed` with a message that says what is wrong with
the result ("the frames are in the wrong order: o_t must come first"), never which
function would give the answer, and never the expected value (a number in a message is a
number to copy).

This module holds the machinery; each lesson's checks are a module of their own (``lesson01`` to
``lesson07``), and ``copycat_lite.checks`` re-exports them all.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from contextlib import contextmanager
from functools import wraps
from typing import Any, NoReturn

import numpy as np
import torch

from ..data import Demonstrations


class CheckFailed(AssertionError):
    """An exercise's result is wrong; the message says how."""


class ForbiddenCall(RuntimeError):
    """The student's code called the package's own version of the step it is asked to write."""


def fail(message: str) -> NoReturn:
    """Stop the check with ``message``: what is wrong, in the exercise's terms."""
    raise CheckFailed(message)


def expect(condition: Any, message: str) -> None:
    """:func:`fail` with ``message`` unless ``condition`` holds."""
    if not condition:
        fail(message)


def passed(summary: str) -> None:
    print(f"correct: {summary}")


# ---------------------------------------------------------------------------------------------
# The package's step switched off while the student's code runs

_student_code_running = 0  # > 0 inside forbidden(): the hidden references refuse to run


def _capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def _switched_off(step: str, called: str, calls: list[str]) -> Callable:
    def switched_off(*args, **kwargs):
        calls.append(called)
        raise ForbiddenCall(f"{_capital(step)} is this exercise's work, to write yourself: the package's version "
                            f"({called}) is switched off while the check runs your code")
    return switched_off


def _package_modules() -> list:
    return [module for name, module in list(sys.modules.items())
            if module is not None and (name == "copycat_lite" or name.startswith("copycat_lite."))]


@contextmanager
def forbidden(*targets: tuple[Any, str], step: str, namespace: dict | None = None):
    """Make each ``(owner, name)`` in ``targets`` raise :class:`ForbiddenCall` inside the block.

    ``owner`` is a module, a module's dotted name, or a class (``(ResidualActionPrediction,
    "streams")`` catches ``model.streams(h)``, and ``model(h)`` when the target is
    ``forward``). A module function is replaced in every loaded ``copycat_lite`` module that
    holds it (``from .networks import stack_frames`` made another name for it), and in
    ``namespace`` (pass the notebook's ``globals()``): a name bound to it there, or to a
    method of it bound to an object, is replaced too. The error names ``step``, the work the
    exercise asks for. Everything is restored on leaving the block, on an error too. A
    forbidden call that the student's code caught and hid still fails the check on leaving.
    """
    global _student_code_running
    undo: list[Callable[[], None]] = []
    calls: list[str] = []

    def replace(place: Any, name: str, value: Any) -> None:
        if isinstance(place, dict):
            old = place[name]
            place[name] = value
            undo.append(lambda: place.__setitem__(name, old) if place.get(name) is value else None)
        elif isinstance(place, type):
            own = name in vars(place)
            old = vars(place).get(name)
            setattr(place, name, value)
            undo.append(lambda: setattr(place, name, old) if own else delattr(place, name))
        else:
            old = getattr(place, name)
            setattr(place, name, value)
            undo.append(lambda: setattr(place, name, old))

    try:
        for owner, name in targets:
            owner = importlib.import_module(owner) if isinstance(owner, str) else owner
            original = getattr(owner, name)
            called = f"{owner.__name__.rsplit('.', 1)[-1]}.{name}"
            off = _switched_off(step, called, calls)
            if isinstance(owner, type):
                replace(owner, name, off)
            else:
                for module in _package_modules():
                    for attribute, value in list(vars(module).items()):
                        if value is original:
                            replace(module, attribute, off)
            for key, value in list((namespace or {}).items()):
                if value is original or getattr(value, "__func__", None) is original:
                    replace(namespace, key, off)
        _student_code_running += 1
        try:
            yield
        finally:
            _student_code_running -= 1
    finally:
        for restore in reversed(undo):
            restore()
    if calls:  # the block ended normally although a forbidden call was made: the error was swallowed
        raise ForbiddenCall(f"{_capital(step)} is this exercise's work, to write yourself: your code called the "
                            f"package's version ({', '.join(dict.fromkeys(calls))}), which is switched off during "
                            "the check, and carried on")


def _hidden(reference: Callable) -> Callable:
    """A reference answer: refuses to run while the student's code runs."""
    @wraps(reference)
    def guarded(*args, **kwargs):
        if _student_code_running:
            raise ForbiddenCall("the check's own answer is not for the checked code to call")
        return reference(*args, **kwargs)
    return guarded


# ---------------------------------------------------------------------------------------------
# Random cases

def new_rng() -> np.random.Generator:
    """A generator without a fixed seed: every run of a check draws new cases."""
    return np.random.default_rng()


def sizes(rng: np.random.Generator, low: int, high: int, n: int) -> list[int]:
    """``n`` integers in ``[low, high]``, at least two of them different (when ``high > low``).

    A constant written where the input's own size belongs (``K = 3``) then fails on every
    run, not only on most runs.
    """
    if high <= low:
        return [low] * n
    values = np.concatenate([rng.choice(np.arange(low, high + 1), size=2, replace=False),
                             rng.integers(low, high + 1, max(n - 2, 0))])
    rng.shuffle(values)
    return [int(v) for v in values[:n]]


def random_frames(rng: np.random.Generator, *shape: int) -> torch.Tensor:
    """float32 values in [0, 1), like the histories the methods read."""
    return torch.from_numpy(rng.random(shape, dtype=np.float32))


def random_actions(rng: np.random.Generator, *shape: int) -> torch.Tensor:
    """float32 values in [-1, 1), like the toy world's pedal."""
    return torch.from_numpy(rng.uniform(-1, 1, shape).astype(np.float32))


def demonstrations(actions: np.ndarray, lengths: list[int], images: np.ndarray | None = None) -> Demonstrations:
    """Demonstrations of consecutive episodes of these ``lengths`` with these ``actions`` (float32), each
    a_(t-1) the step before's and 0 at each episode's start; ``images`` blank 2x2 frames unless given."""
    timesteps = np.concatenate([np.arange(k) for k in lengths]).astype(np.int32)
    episodes = np.concatenate([[i] * k for i, k in enumerate(lengths)]).astype(np.int32)
    starts = timesteps == 0
    actions = np.asarray(actions).astype(np.float32)
    prev = np.zeros_like(actions)
    prev[1:] = actions[:-1]
    prev[starts] = 0.0
    if images is None:
        images = np.zeros((len(actions), 2, 2, 3), np.uint8)
    return Demonstrations(images, actions, prev, starts, timesteps, episodes)


def history_shapes(rng: np.random.Generator, n: int = 6, batch=(1, 5), frames=(2, 6), channels=(1, 4),
                   height=(3, 9), width=(3, 9)) -> list[tuple[int, int, int, int, int]]:
    """``n`` shapes ``(B, K, C, H, W)``, each size drawn in its range (bounds included)."""
    return list(zip(*(sizes(rng, low, high, n) for low, high in (batch, frames, channels, height, width))))


def seeded(rng: np.random.Generator, build: Callable[[], Any]) -> Any:
    """``build()`` with torch's global generator seeded from ``rng`` and restored afterwards
    (a model's initialisation varies per run, and the lesson's own random draws are untouched)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(rng.integers(2**31)))
        return build()


def rule_out(slips: dict[str, float], out: float, expected: float, apart: float, same: float) -> None:
    """:func:`fail` with the first slip's message whose value ``out`` is (within ``apart``), unless that value is
    also the right one (within ``same`` of ``expected``)."""
    for message, wrong in slips.items():
        expect(abs(out - wrong) > apart or abs(wrong - expected) < same, message)


def _close(a: torch.Tensor, b: torch.Tensor, rtol: float = 1e-5, atol: float = 1e-6) -> bool:
    return isinstance(a, torch.Tensor) and a.shape == b.shape and torch.allclose(a.detach().double(),
                                                                                b.detach().double(), rtol, atol)


def _frame_name(k: int) -> str:
    return "o_t" if k == 0 else f"o_(t-{k})"
