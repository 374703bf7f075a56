"""The two data windows of PCE maximum likelihood, and what happens to them at load changes.

* The **long** window holds every sample since the last load change (or reset): its sums are
  accumulated block by block (:meth:`Sums.accumulate`). Its minimum is the estimate.
* The **short** window holds the last ``change_window_s`` of samples, or only those since the
  vehicle drove on after a stop, if that is more recent. It is never accumulated on its own: it is
  the long window minus a snapshot of it (:meth:`Sums.minus`), taken at every check (2 s) and at
  every resume, so it costs a copy per check instead of a second Gram matrix updated every block,
  and it is an exact rectangular window.

A load change is decided by comparing the two (:mod:`.pce_ml`); then the long window either takes
the short one's data (the change happened at a stop: everything since the resume is the new
load) or restarts (a change while moving: what came before the detection is mixed).

Each window's score variance (the Newey-West sums, :class:`~.likelihood.ScoreVariance`) is kept
the same way: the long window's scores at the long estimate, the short window's at the short
estimate, the latter cumulated and differenced like the data.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .base import BoolArray, FloatArray
from .likelihood import ScoreVariance, Sums

#: The data sums a snapshot holds (not the score variance, kept beside them; not the prior).
_DATA = ("szz", "s", "gram", "noise", "n")


class Windows:
    """Long and short windows of ``count`` estimators.

    Parameters
    ----------
    count, q : int
        Estimators and collocation nodes.
    lags : int
        Newey-West lags [blocks].
    window_blocks : int
        Length of the short window [blocks].
    snap_every : int
        Blocks between two snapshots (the short window's length is a multiple of it).
    """

    def __init__(self, count: int, q: int, lags: int, window_blocks: int, snap_every: int) -> None:
        self.count, self.q = count, q
        self.long = Sums.zeros(count, q)
        self.scores = ScoreVariance((2, count), lags)
        self.short_var = np.zeros((count, 3, 3))  # cumulated since the long window began
        self.window_blocks = window_blocks
        self.snap_every = snap_every
        self._snaps: deque[tuple[Sums, FloatArray, BoolArray]] = deque(
            maxlen=max(1, window_blocks // snap_every)
        )
        self._resume = _Snapshot.empty(count, q)
        self.resume_age = np.full(count, -1, dtype=np.int64)  # blocks since the resume; -1 none

    # ------------------------------------------------------------------ data
    def add_block(
        self,
        y: FloatArray,
        z: FloatArray,
        weight: FloatArray,
        twin: FloatArray,
        scores: FloatArray,
        blocks: int,
    ) -> None:
        """Fold one block: the data into the long window, the two windows' scores (2, count, 3)
        into their variances; every ``snap_every`` blocks, a snapshot."""
        self.long.accumulate(y, z, weight, twin)
        var = self.scores.push(scores)
        self.long.score_var += var[0]
        self.short_var += var[1]
        self.resume_age[self.resume_age >= 0] += 1
        if blocks % self.snap_every == 0:
            valid = np.ones(self.count, dtype=bool)
            self._snaps.append((self.long.data_copy(), self.short_var.copy(), valid))

    def short(self) -> Sums:
        """The short window's sums: the long window minus the right snapshot, per estimator.

        That is the snapshot of the last resume if it is more recent than the window's length,
        else the oldest valid rolling snapshot, else none (the long window began within it).
        """
        out = Sums.zeros(self.count, self.q)
        recent = (self.resume_age >= 0) & (self.resume_age < self.window_blocks)
        for c in range(self.count):
            ref = self._reference(c, bool(recent[c]))
            for name in _DATA:
                now = getattr(self.long, name)[c]
                getattr(out, name)[c] = now if ref is None else now - getattr(ref[0], name)[c]
            out.score_var[c] = self.short_var[c] - (0.0 if ref is None else ref[1][c])
        return out

    def _reference(self, c: int, recent_resume: bool) -> tuple[Sums, FloatArray] | None:
        """The snapshot estimator ``c``'s short window starts at (data and score variance)."""
        if recent_resume:
            return self._resume.data, self._resume.var
        for data, var, valid in self._snaps:  # oldest first: the first valid one wins
            if valid[c]:
                return data, var
        return None

    # ------------------------------------------------------------------ events
    def resume(self, mask: BoolArray) -> None:
        """Driving on after a stop: the short window starts here for these estimators."""
        self._resume.put(self.long.data_copy(), self.short_var, mask, override=True)
        self.resume_age[mask] = 0
        self.scores.ring[1][mask] = 0.0

    def since_resume(self, mask: BoolArray) -> BoolArray:
        """Of ``mask``, the estimators whose short window holds only post-stop data."""
        return np.asarray(mask & (self.resume_age >= 0))

    def take_short(self, mask: BoolArray) -> None:
        """A load change found after a stop: the long window keeps only the post-stop data."""
        short = self.long.minus(self._resume.data)
        for name in _DATA:
            getattr(self.long, name)[mask] = getattr(short, name)[mask]
        self.long.score_var[mask] = (self.short_var - self._resume.var)[mask]
        self.long.clear_prior(mask)
        self.scores.ring[0][mask] = self.scores.ring[1][mask]
        self._restart_short(mask)

    def restart(self, mask: BoolArray) -> None:
        """The long window starts afresh (a reset, or a load change while moving)."""
        self.long.clear(mask)
        self.scores.ring[0][mask] = 0.0
        self._restart_short(mask)

    def _restart_short(self, mask: BoolArray) -> None:
        """The long window changed under the snapshots: none of them applies any more."""
        self.short_var[mask] = 0.0
        self.scores.ring[1][mask] = 0.0
        for _, _, valid in self._snaps:
            valid[mask] = False
        self.resume_age[mask] = -1


class _Snapshot:
    """Per-estimator selection of snapshot data: rows are filled from several snapshots."""

    def __init__(self, data: Sums, var: FloatArray) -> None:
        self.data = data
        self.var = var
        self.taken = np.zeros(len(var), dtype=bool)

    @classmethod
    def empty(cls, count: int, q: int) -> _Snapshot:
        return cls(Sums.zeros(count, q), np.zeros((count, 3, 3)))

    def put(self, data: Sums, var: FloatArray, mask: BoolArray, override: bool = False) -> None:
        rows = mask if override else mask & ~self.taken
        if not rows.any():
            return
        for name in _DATA:
            getattr(self.data, name)[rows] = getattr(data, name)[rows]
        self.var[rows] = var[rows]
        self.taken |= rows
