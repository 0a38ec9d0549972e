"""Rejection of bad input at a node boundary: one exception type naming the field, and a counter.

No ROS import. The policy (docs/architecture.md, "Bad input and faults"): a bad message is rejected with one clear log line (once per
kind, so a flood of NaNs does not flood the log) and a counter in the node's status; the node keeps
its last good input and goes on.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np

# The kinds of rejection, as counted in status topics.
NON_FINITE = "non_finite"
JOINT_NAMES = "joint_names"
LENGTH = "length"
TIME_ORDER = "time_order"
EMPTY = "empty"
STALE = "stale"
FRAME_ID = "frame_id"
OUT_OF_RANGE = "out_of_range"
KINDS = (NON_FINITE, JOINT_NAMES, LENGTH, TIME_ORDER, EMPTY, STALE, FRAME_ID, OUT_OF_RANGE)


class MessageRejected(ValueError):
    """A message that must not be used. `field` names the offending field as it is spelled in the
    message (e.g. "points[3].positions[1]"), `kind` is one of KINDS."""

    def __init__(self, kind: str, field: str, detail: str):
        self.kind = kind
        self.field = field
        self.detail = detail
        super().__init__(f"{kind} in {field}: {detail}")


def require_finite(values, field: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    bad = ~np.isfinite(arr)
    if bad.any():
        index = np.argwhere(bad)[0]
        where = "".join(f"[{i}]" for i in index) if arr.ndim else ""
        raise MessageRejected(NON_FINITE, f"{field}{where}", f"value {arr[tuple(index)]!r}")
    return arr


class RejectionCounter:
    """Counts rejections per kind and logs the first of each kind (then every `relog_every`-th)."""

    def __init__(self, log: Callable[[str], None] | None = None, relog_every: int = 1000):
        self.counts: Counter[str] = Counter()
        self._log = log
        self._relog_every = relog_every

    def reject(self, source: str, error: MessageRejected) -> None:
        self.counts[error.kind] += 1
        n = self.counts[error.kind]
        if self._log is not None and (n == 1 or n % self._relog_every == 0):
            self._log(f"rejected {source} ({n} so far of kind {error.kind}): {error}")

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self, prefix: str = "rejected_") -> dict[str, int]:
        out = {f"{prefix}{k}": int(v) for k, v in sorted(self.counts.items())}
        out[f"{prefix}total"] = self.total
        return out
