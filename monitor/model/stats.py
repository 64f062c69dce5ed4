"""Statistics kept over a stream of values, one value at a time."""

from __future__ import annotations

import heapq
import math


class RunningMedian:
    """The median of the values added so far (as ``np.median`` of them), in O(log n) per value:
    the lower half in a max-heap, the upper half in a min-heap, the lower one the longer by at
    most one."""

    def __init__(self) -> None:
        self._low: list[float] = []  # negated: a max-heap
        self._high: list[float] = []

    def __len__(self) -> int:
        return len(self._low) + len(self._high)

    def add(self, value: float) -> None:
        if self._low and value > -self._low[0]:
            heapq.heappush(self._high, value)
        else:
            heapq.heappush(self._low, -value)
        if len(self._low) > len(self._high) + 1:
            heapq.heappush(self._high, -heapq.heappop(self._low))
        elif len(self._high) > len(self._low):
            heapq.heappush(self._low, -heapq.heappop(self._high))

    def median(self) -> float:
        """NaN before the first value."""
        if not self._low:
            return math.nan
        if len(self._low) > len(self._high):
            return -self._low[0]
        return 0.5 * (self._high[0] - self._low[0])
