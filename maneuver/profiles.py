"""Time profiles of loads: impulse, ramp, step, harmonic and tabulated.

A profile is a scalar function of time (N for a force, N m for a moment) that multiplies the
unit spatial load of :mod:`modal_db.loads`. ``value(t)`` is right-continuous and
``value(t, left=True)`` gives the left limit, so that a step of an integrator that ends on a
jump sees the value before it and the next step the value after it. Every profile lists its
breakpoints, where it or its slope jumps: with a step boundary on each, a piecewise-linear load
update is exact for ramps, steps and rectangular pulses.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from modal_db.fields import Reader

PROFILE_TYPES = ("impulse", "ramp", "step", "harmonic", "table")


@dataclass(frozen=True)
class Impulse:
    """A pulse of total ``impulse`` (N s) over ``duration`` (s) from ``start``: rectangular
    (height I / T) or half-sine (peak pi I / (2 T), same area)."""

    impulse: float
    duration: float
    start: float = 0.0
    shape: str = "rectangular"

    def value(self, t: np.ndarray, left: bool = False) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        s = (t - self.start) / self.duration
        inside = ((s > 0.0) & (s <= 1.0)) if left else ((s >= 0.0) & (s < 1.0))
        if self.shape == "rectangular":
            return np.where(inside, self.impulse / self.duration, 0.0)
        return np.where(inside, np.pi * self.impulse / (2.0 * self.duration) * np.sin(np.pi * s),
                        0.0)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start, self.start + self.duration)


@dataclass(frozen=True)
class Ramp:
    """Linear rise from 0 at ``start`` to ``peak`` at ``start + rise_time``, then held
    (``after = "hold"``) or removed (``after = "release"``)."""

    peak: float
    rise_time: float
    start: float = 0.0
    after: str = "hold"

    def value(self, t: np.ndarray, left: bool = False) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        s = np.clip((t - self.start) / self.rise_time, 0.0, None)
        up = (s <= 1.0) if left else (s < 1.0)
        rising = np.where(up, self.peak * s, 0.0)
        held = np.where(~up, self.peak if self.after == "hold" else 0.0, 0.0)
        return rising + held

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start, self.start + self.rise_time)


@dataclass(frozen=True)
class Step:
    """``magnitude`` from ``start`` on."""

    magnitude: float
    start: float = 0.0

    def value(self, t: np.ndarray, left: bool = False) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        on = (t > self.start) if left else (t >= self.start)
        return np.where(on, self.magnitude, 0.0)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start,)


@dataclass(frozen=True)
class Harmonic:
    """``amplitude sin(2 pi f (t - start) + phase)`` from ``start`` on."""

    amplitude: float
    frequency_hz: float
    phase: float = 0.0
    start: float = 0.0

    def value(self, t: np.ndarray, left: bool = False) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        on = (t > self.start) if left else (t >= self.start)
        return np.where(on, self.amplitude * np.sin(
            2 * np.pi * self.frequency_hz * (t - self.start) + self.phase), 0.0)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start,)


@dataclass(frozen=True)
class Table:
    """Linear interpolation in (t, value) pairs; zero outside the table."""

    t: tuple[float, ...]
    values: tuple[float, ...]

    def value(self, t: np.ndarray, left: bool = False) -> np.ndarray:
        # Continuous inside; the table's ends jump to zero, like the other profiles' ends.
        t = np.asarray(t, dtype=float)
        v = np.interp(t, self.t, self.values, left=0.0, right=0.0)
        if left:
            v = np.where(t == self.t[0], 0.0, v)
        else:
            v = np.where(t == self.t[-1], 0.0, v)
        return v

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return tuple(self.t)


Profile = Impulse | Ramp | Step | Harmonic | Table


def parse_profile(rd: Reader, t: Mapping, p: str) -> Profile:
    """Validate a ``[loads.<name>.profile]`` table (field path ``p``)."""
    kind = rd.string(t, "type", p, choices=PROFILE_TYPES)
    if kind == "impulse":
        rd.known(t, p, ("type", "impulse", "duration", "start", "shape"))
        return Impulse(rd.number(t, "impulse", p, unit="N s"),
                       rd.number(t, "duration", p, positive=True, unit="s"),
                       rd.number(t, "start", p, default=0.0, nonnegative=True, unit="s"),
                       rd.string(t, "shape", p, default="rectangular",
                                 choices=("rectangular", "half-sine")))
    if kind == "ramp":
        rd.known(t, p, ("type", "peak", "rise_time", "start", "after"))
        return Ramp(rd.number(t, "peak", p, unit="N"),
                    rd.number(t, "rise_time", p, positive=True, unit="s"),
                    rd.number(t, "start", p, default=0.0, nonnegative=True, unit="s"),
                    rd.string(t, "after", p, default="hold", choices=("hold", "release")))
    if kind == "step":
        rd.known(t, p, ("type", "magnitude", "start"))
        return Step(rd.number(t, "magnitude", p, unit="N"),
                    rd.number(t, "start", p, default=0.0, nonnegative=True, unit="s"))
    if kind == "harmonic":
        rd.known(t, p, ("type", "amplitude", "frequency_hz", "phase_deg", "start"))
        return Harmonic(rd.number(t, "amplitude", p, unit="N"),
                        rd.number(t, "frequency_hz", p, positive=True, unit="Hz"),
                        np.radians(rd.number(t, "phase_deg", p, default=0.0, unit="deg")),
                        rd.number(t, "start", p, default=0.0, nonnegative=True, unit="s"))
    rd.known(t, p, ("type", "t", "value"))
    times = rd.number_list(t, "t", p)
    values = rd.number_list(t, "value", p)
    if len(times) < 2 or len(times) != len(values):
        raise rd.fail(f"{p}.value", f"as many values as times (at least 2); t has "
                      f"{len(times)}", len(values))
    if any(b <= a for a, b in zip(times, times[1:])):
        raise rd.fail(f"{p}.t", "strictly increasing times (s)", list(times))
    return Table(times, values)
