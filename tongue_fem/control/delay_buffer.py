"""Fixed-capacity ring buffer of time-stamped samples, read at a delayed time.

The lambda controller pushes the macro-fiber lengths (t, l (n_fibers,)) once per accepted step and
reads them back at t - D (the feedback delay D). Samples are interpolated linearly in time, so

* at a stored time the stored sample comes back exactly;
* with a constant step dt and D = k dt the k-steps-old sample comes back exactly;
* a delay that is not a multiple of dt, or a run whose dt changes, is still exact to the step
  (linear interpolation between the two samples that bracket t - D).

Before the first stored time the first sample is returned (the rest posture: the history before
t = 0 is taken constant), and the rate there is zero.
"""
from __future__ import annotations

import math

import numpy as np


class DelayBufferError(RuntimeError):
    """The requested delayed time is no longer in the buffer (its capacity is too small)."""


def capacity_for(delay: float, dt: float, margin: int = 8) -> int:
    """Number of samples a buffer needs to serve a delay ``delay`` [s] at step ``dt`` [s].

    ceil(delay / dt) + 1 samples bracket t - delay; ``margin`` extra samples cover the neighbour
    used by the central-difference rate and a step that later shrinks a little. Pass the smallest
    step the run may take as ``dt``.
    """
    if dt <= 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if delay < 0:
        raise ValueError(f"delay must be >= 0, got {delay}")
    return int(math.ceil(delay / dt - 1e-9)) + 2 + int(margin)


class DelayBuffer:
    """Ring buffer of (t, values (n_channels,)) samples with linear interpolation in time.

    Parameters
    ----------
    capacity : int, number of samples kept (the oldest is overwritten once full)
    n_channels : int, values per sample
    delay : float [s] or None, the delay this buffer serves (only used in error messages)

    Times must increase from push to push; pushing the same time again replaces the newest sample
    (an integrator that re-runs a rejected step may do so).
    """

    def __init__(self, capacity: int, n_channels: int, delay: float | None = None):
        capacity = int(capacity)
        if capacity < 2:
            raise ValueError(f"DelayBuffer capacity must be >= 2, got {capacity}")
        self.capacity = capacity
        self.n_channels = int(n_channels)
        self.delay = delay
        self._t = np.zeros(capacity)
        self._v = np.zeros((capacity, self.n_channels))
        self._start = 0          # physical index of the oldest stored sample
        self._count = 0          # number of stored samples
        self._pushed = 0         # total pushes (to know whether the first sample was overwritten)

    # ----------------------------------------------------------------- storage
    def __len__(self) -> int:
        return self._count

    def clear(self) -> None:
        self._start = 0
        self._count = 0
        self._pushed = 0

    @property
    def overwritten(self) -> bool:
        """True once the very first sample has been dropped."""
        return self._pushed > self._count

    def _phys(self, i: int) -> int:
        return (self._start + i) % self.capacity

    def time(self, i: int) -> float:
        """Time of the i-th stored sample, 0 = oldest, -1 = newest."""
        if i < 0:
            i += self._count
        return float(self._t[self._phys(i)])

    def values(self, i: int) -> np.ndarray:
        """Values (n_channels,) of the i-th stored sample (a view), 0 = oldest, -1 = newest."""
        if i < 0:
            i += self._count
        return self._v[self._phys(i)]

    @property
    def t_oldest(self) -> float:
        return self.time(0)

    @property
    def t_newest(self) -> float:
        return self.time(-1)

    def push(self, t: float, values) -> None:
        """Store a sample at time ``t`` [s]; ``values`` (n_channels,)."""
        t = float(t)
        vals = np.asarray(values, dtype=np.float64).reshape(self.n_channels)
        if self._count:
            tn = self.t_newest
            if t == tn:
                self._v[self._phys(self._count - 1)] = vals
                return
            if t < tn:
                raise ValueError(f"DelayBuffer.push: time {t!r} is before the newest stored time {tn!r}")
        if self._count < self.capacity:
            j = self._phys(self._count)
            self._count += 1
        else:
            j = self._start
            self._start = (self._start + 1) % self.capacity
        self._t[j] = t
        self._v[j] = vals
        self._pushed += 1

    # ----------------------------------------------------------------- search
    def _locate(self, tq: float) -> tuple[int, float]:
        """Logical index i and weight w with tq = (1-w) t_i + w t_{i+1}; checks the range.

        Returns (i, w) with 0 <= i < count - 1, or (count - 1, 0.0) at/after the newest sample and
        (-1, 0.0) before the first sample ever stored.
        """
        n = self._count
        if n == 0:
            raise DelayBufferError("DelayBuffer is empty: push the initial state before sampling it")
        t0 = self.t_oldest
        if tq < t0:
            if not self.overwritten:
                return -1, 0.0
            lag = self.t_newest - tq
            d = f"the delay {self.delay:g} s" if self.delay is not None else f"a lag of {lag:g} s"
            raise DelayBufferError(
                f"DelayBuffer: time {tq:.9g} s ({d} behind the newest sample at {self.t_newest:.9g} s) "
                f"fell out of the buffer, which holds {self.capacity} samples back to {t0:.9g} s; "
                f"raise the capacity (capacity_for(delay, dt_min)) or enlarge the step")
        tn = self.t_newest
        if tq >= tn:
            return n - 1, 0.0
        lo, hi = 0, n - 1           # t_lo <= tq < t_hi
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._t[self._phys(mid)] <= tq:
                lo = mid
            else:
                hi = mid
        ta = self._t[self._phys(lo)]
        tb = self._t[self._phys(hi)]
        return lo, float((tq - ta) / (tb - ta))

    # ----------------------------------------------------------------- reads
    def sample(self, t_query: float, out: np.ndarray | None = None) -> np.ndarray:
        """Values (n_channels,) at time ``t_query`` [s], linearly interpolated.

        Exact at stored times; the first sample before the first stored time; the newest sample
        after the newest time (no extrapolation). Raises DelayBufferError when ``t_query`` is older
        than the oldest sample still stored.
        """
        i, w = self._locate(float(t_query))
        if out is None:
            out = np.empty(self.n_channels)
        if i < 0:
            out[:] = self.values(0)
        elif w == 0.0:
            out[:] = self.values(i)
        else:
            a = self.values(i)
            b = self.values(i + 1)
            out[:] = a + w * (b - a)
        return out

    def _node_rate(self, i: int) -> np.ndarray:
        """d(values)/dt at stored sample i: 3-point non-uniform central difference inside,
        backward difference at the newest, forward at the oldest once the run's start has been
        dropped (0 at the run's first sample: the history before it is at rest)."""
        n = self._count
        if n < 2:
            return np.zeros(self.n_channels)
        if 0 < i < n - 1:
            tm, t0, tp = self.time(i - 1), self.time(i), self.time(i + 1)
            h1, h2 = t0 - tm, tp - t0
            fm, f0, fp = self.values(i - 1), self.values(i), self.values(i + 1)
            # exact for quadratics with any spacing
            return (h1 * h1 * fp - h2 * h2 * fm + (h2 * h2 - h1 * h1) * f0) / (h1 * h2 * (h1 + h2))
        if i == n - 1:
            return (self.values(i) - self.values(i - 1)) / (self.time(i) - self.time(i - 1))
        # i == 0, the oldest sample: the start of the run is at rest (the history before it is
        # constant), so its rate is 0; once the start has been dropped, a forward difference
        if not self.overwritten:
            return np.zeros(self.n_channels)
        return (self.values(1) - self.values(0)) / (self.time(1) - self.time(0))

    def rate(self, t_query: float, h: float | None = None, out: np.ndarray | None = None) -> np.ndarray:
        """Rate d(values)/dt (n_channels,) [1/s x value units] at time ``t_query`` [s].

        h None: from the stored samples only: at a stored sample the 3-point central difference of
        its neighbours (correct to second order with non-uniform steps; backward difference at the
        newest sample), linearly interpolated between the two bracketing samples. h > 0: the
        difference quotient (sample(t + h/2) - sample(t - h/2)) / h over a window of width h
        (shifted back so it does not reach past the newest sample), a smoother estimate.
        Zero before the first stored time (rest).
        """
        tq = float(t_query)
        if out is None:
            out = np.empty(self.n_channels)
        if h is not None:
            h = float(h)
            if h <= 0:
                raise ValueError(f"rate window h must be > 0, got {h}")
            hi = min(tq + 0.5 * h, self.t_newest)
            lo = hi - h
            out[:] = (self.sample(hi) - self.sample(lo)) / h
            return out
        i, w = self._locate(tq)
        if i < 0:
            out[:] = 0.0
        elif w == 0.0:
            out[:] = self._node_rate(i)
        else:
            a = self._node_rate(i)
            b = self._node_rate(i + 1)
            out[:] = a + w * (b - a)
        return out

    def history(self) -> tuple[np.ndarray, np.ndarray]:
        """Stored samples oldest first: times (count,) and values (count, n_channels) (copies)."""
        idx = (self._start + np.arange(self._count)) % self.capacity
        return self._t[idx].copy(), self._v[idx].copy()
