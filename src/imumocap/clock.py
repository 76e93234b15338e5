"""Clocks for the frame loop: the real monotonic clock, and a fake one for tests and headless work.

The app reads time only through a clock object (house style rule 10), so the whole loop runs on a
:class:`FakeClock` in tests and headless replay, deterministically, and on :class:`MonotonicClock`
live. Both count on the time base of :func:`time.monotonic_ns`, the base of ``Sample.t_ns`` for
live sensors, so a sample's age is ``clock.now_ns() - sample.t_ns`` whichever clock runs. A source
driven by ``pump(now_s)`` (demo performer, replay) stamps its samples with the clock it is pumped
with, so ages stay right on a fake clock too.

The frame loop calls :meth:`Clock.tick` once at the end of every frame: the fake clock advances
by its step there; the real clock does nothing (a window waits for vsync in ``swap_buffers``).
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """What the frame loop needs of a clock."""

    def now_ns(self) -> int:
        """Current time, nanoseconds on the monotonic time base."""
        ...

    def now_s(self) -> float:
        """Current time in seconds (``now_ns() / 1e9``)."""
        ...

    def tick(self) -> None:
        """End of a frame (the fake clock advances here)."""
        ...


class MonotonicClock:
    """The real clock: :func:`time.monotonic_ns`."""

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def now_s(self) -> float:
        return time.monotonic_ns() * 1e-9

    def tick(self) -> None:
        pass

    def __call__(self) -> float:
        return self.now_s()


class FakeClock:
    """A clock that moves only when told: by ``step_s`` at each :meth:`tick`, or by :meth:`advance`.

    Parameters
    ----------
    step_s : float
        Seconds added at every tick (one frame), e.g. ``1 / 30``. Kept as whole nanoseconds so a
        long run does not accumulate rounding.
    start_s : float
        The reading before the first tick.

    The instance is callable (returns seconds), so it can be handed to anything that takes a
    ``clock() -> float`` function, such as :class:`~imumocap.sources.replay.ReplaySource`.
    """

    def __init__(self, step_s: float = 1.0 / 30.0, start_s: float = 0.0) -> None:
        if not (step_s >= 0.0 and step_s < 3600.0):
            raise ValueError(f"FakeClock step_s must be in [0, 3600) s, got {step_s!r}")
        self.step_ns = round(step_s * 1e9)
        self._t_ns = round(start_s * 1e9)
        self.ticks = 0

    @property
    def step_s(self) -> float:
        return self.step_ns * 1e-9

    def now_ns(self) -> int:
        return self._t_ns

    def now_s(self) -> float:
        return self._t_ns * 1e-9

    def tick(self) -> None:
        self._t_ns += self.step_ns
        self.ticks += 1

    def advance(self, seconds: float) -> None:
        """Move forward by ``seconds`` (>= 0) outside the frame rhythm."""
        if seconds < 0:
            raise ValueError(f"a clock cannot go back ({seconds} s)")
        self._t_ns += round(seconds * 1e9)

    def __call__(self) -> float:
        return self.now_s()
