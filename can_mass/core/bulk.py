"""The pipeline fed with arrays of samples: the fast offline path of ``can-mass replay``.

:class:`BulkPipeline` is the :class:`~can_mass.core.pipeline.EstimatorPipeline` with one more
way in: :meth:`~BulkPipeline.push_frames` takes the accepted sensor frames of a whole chunk
of a log, in file order, as arrays, and does what :meth:`~EstimatorPipeline.push` would have
done with them one by one, with the same estimates, statuses and counters.

How. A stream whose frames come in order of SampleIndex (each corner once per sample,
gaps allowed) is processed by the pipeline sample after sample, each exactly once, in the
same state whenever its frames arrive: a sample waits only for frames that, in such a
stream, arrive before any frame of a later sample could make it overdue. So the samples
are put in a table (present, ``zu''``, ``zs''`` per corner) and processed in order:

* a *steady* stretch (all four corners present and running, no HOLD) is what ``_process``
  does with nothing to decide: one estimator step with every corner adapting. It runs
  through the estimator's ``run`` up to the next published batch, and the corners' state
  is moved on at once;
* any other sample (a corner missing, restarting or re-settling) goes through the
  pipeline's own ``_process``, with the samples after it in the buffer it bridges from.

What this cannot take is raised as :class:`StreamingNeeded`, and the caller replays the
file through the streaming node instead: a frame out of order of SampleIndex, a repeated
sample, a jump the pipeline resynchronizes on, a corner that resumes after a silence (its
first frame may find its sample gone: ``late``), an estimator step that fails. Sensor
statuses and commands never get here (the caller sends those files to the streaming node).
tests/core/test_bulk.py holds the two paths to the same batches and counters on logs with
faults.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from can_mass.core.corners import RUN
from can_mass.core.estimates import EstimateBatch
from can_mass.core.pipeline import N_CORNERS, BufferedSample, EstimatorPipeline, PipelineConfig
from can_mass.errors import InputError
from can_mass.wire.dbc import SAMPLE_INDEX_MODULUS

_HALF = SAMPLE_INDEX_MODULUS // 2


class StreamingNeeded(Exception):
    """The stream takes a path only the streaming pipeline has (the reason is the message)."""


class BulkPipeline(EstimatorPipeline):
    """The pipeline, fed with arrays of in-order samples (see the module docstring)."""

    def __init__(self, config: PipelineConfig | None = None) -> None:
        super().__init__(config)
        self._base = 0  # unwrapped SampleIndex of row 0 of the table
        self._present = np.zeros((0, N_CORNERS), dtype=bool)
        self._zu = np.zeros((0, N_CORNERS))
        self._zs = np.zeros((0, N_CORNERS))
        self._last_raw = 0  # SampleIndex of the last frame, as received
        self._last_k = 0  # ... unwrapped
        self._heard_at = np.zeros(N_CORNERS, dtype=np.int64)  # last frame's sample, per corner

    def push_frames(
        self,
        corner: NDArray[np.intp],
        sample_index: NDArray[np.int64],
        zu_dd: NDArray[np.float64],
        zs_dd: NDArray[np.float64],
    ) -> list[EstimateBatch]:
        """Accepted sensor frames, in file order; returns the batches they complete.

        Parameters
        ----------
        corner : ndarray of int, (n,)
            0 FL, 1 FR, 2 RL, 3 RR.
        sample_index : ndarray of int, (n,)
            SampleIndex as received (16 bits, wrapping).
        zu_dd, zs_dd : ndarray of float, (n,)
            Unsprung and sprung acceleration [m/s^2].

        Raises
        ------
        StreamingNeeded
            The frames take a path of the streaming pipeline (see the module docstring);
            this pipeline is then not to be used any more.
        """
        if corner.size == 0:
            return []
        k = self._unwrap(sample_index.astype(np.int64))
        self._check_order(k, corner)
        self._put(k, corner, zu_dd, zs_dd)
        self._newest = max(self._newest, int(k[-1]))
        return self._run_ready()

    def finish(self) -> list[EstimateBatch]:
        """Nothing more comes: what is ready is processed (as it would have been, streamed)."""
        if self._next is None:
            return []  # not one sample came (a log of other messages)
        return self._run_ready()

    # ------------------------------------------------------------------ align
    def _unwrap(self, raw: NDArray[np.int64]) -> NDArray[np.int64]:
        if self._next is None:
            self._start(int(raw[0]))
            self._last_raw = self._last_k = int(raw[0])
            self._heard_at[:] = int(raw[0]) - 1
            self._base = int(raw[0])
        before = np.concatenate([[self._last_raw], raw[:-1]])
        step = (raw - before + _HALF) % SAMPLE_INDEX_MODULUS - _HALF
        if (step < 0).any():
            raise StreamingNeeded("a frame arrived behind a later sample")
        # A step this long could take a frame beyond the pipeline's window (resync/jump).
        if (step + self.limits.bridge > self.limits.fault).any():
            raise StreamingNeeded("SampleIndex jumps beyond the pipeline's window")
        k: NDArray[np.int64] = self._last_k + np.cumsum(step)
        self._last_raw, self._last_k = int(raw[-1]), int(k[-1])
        return k

    def _check_order(self, k: NDArray[np.int64], corner: NDArray[np.intp]) -> None:
        """Each corner once per sample; no corner back from a silence behind its sample."""
        # Within each sample (a run of equal k), every corner at most once: the sum of the
        # corners' bits equals their union (cheaper than a sort of the whole chunk).
        starts = np.flatnonzero(np.concatenate([[True], k[1:] != k[:-1]]))
        bits = np.left_shift(1, corner)
        if (np.add.reduceat(bits, starts) != np.bitwise_or.reduceat(bits, starts)).any():
            raise StreamingNeeded("a corner sent one sample twice")
        row = k - self._base
        old = row < self._present.shape[0]
        if old.any() and self._present[row[old], corner[old]].any():
            raise StreamingNeeded("a corner sent one sample twice")
        # A corner back from a silence, whose sample may have been complete without it
        # when its frame came: the streaming pipeline then dropped the frame as late.
        carried = self._heard_at.copy()
        mine = [np.flatnonzero(corner == c) for c in range(N_CORNERS)]
        for c in range(N_CORNERS):
            if not mine[c].size:
                continue
            heard = np.concatenate([[carried[c]], k[mine[c][:-1]]])
            for i in mine[c][k[mine[c]] - heard > self.limits.silent]:
                if self._may_be_late(int(i), k, corner, mine, carried):
                    raise StreamingNeeded("a corner resumes after a silence")
            self._heard_at[c] = k[mine[c][-1]]

    def _may_be_late(
        self,
        i: int,
        k: NDArray[np.int64],
        corner: NDArray[np.intp],
        mine: list[NDArray[np.intp]],
        carried: NDArray[np.int64],
    ) -> bool:
        """Frame ``i`` of a resuming corner: had every other corner that is not silent
        already sent its sample (so that the sample may have gone without it)?"""
        ki, c = int(k[i]), int(corner[i])
        arrived = set(corner[:i][k[:i] == ki].tolist())
        row = ki - self._base
        if 0 <= row < self._present.shape[0]:  # frames of the sample in an earlier chunk
            arrived |= set(np.flatnonzero(self._present[row]).tolist())
        for d in range(N_CORNERS):
            if d == c or d in arrived:
                continue
            earlier = mine[d][k[mine[d]] < ki]
            last = int(k[earlier[-1]]) if earlier.size else int(carried[d])
            if ki - last <= self.limits.silent:
                return False  # d is still to come, and the sample waits for it
        return True

    def _put(
        self,
        k: NDArray[np.int64],
        corner: NDArray[np.intp],
        zu_dd: NDArray[np.float64],
        zs_dd: NDArray[np.float64],
    ) -> None:
        """Samples into the table, whose row 0 is the next sample to process."""
        assert self._next is not None
        drop = self._next - self._base
        rows = int(k[-1]) - self._next + 1
        keep = slice(drop, drop + rows)
        present = np.zeros((rows, N_CORNERS), dtype=bool)
        zu = np.zeros((rows, N_CORNERS))
        zs = np.zeros((rows, N_CORNERS))
        old = self._present[keep].shape[0]
        present[:old], zu[:old], zs[:old] = self._present[keep], self._zu[keep], self._zs[keep]
        row = k - self._next
        present[row, corner] = True
        zu[row, corner] = zu_dd
        zs[row, corner] = zs_dd
        self._base = self._next
        self._present, self._zu, self._zs = present, zu, zs

    # ------------------------------------------------------------------ process
    def _run_ready(self) -> list[EstimateBatch]:
        """Process samples in order while the streaming pipeline would have processed them."""
        out: list[EstimateBatch] = []
        assert self._next is not None
        overdue = self._newest - self.limits.bridge  # samples before this are overdue
        while self._next <= self._newest:
            row = self._next - self._base
            if self._next >= overdue and not self._complete(row):
                break
            if self._steady(row):
                out.extend(self._run_steady(row))
            else:
                batch = self._process_one(row)
                if batch is not None:
                    out.append(batch)
        return out

    def _complete(self, row: int) -> bool:
        """Every corner that is not silent has sent this sample (``_drain``'s rule)."""
        present = self._present[row]
        if not present.any():
            return False  # not in the streaming buffer at all
        k, silent = self._next, self.limits.silent
        assert k is not None
        return all(present[c] or k - state.last_k > silent for c, state in enumerate(self.corners))

    def _steady(self, row: int) -> bool:
        return bool(self._present[row].all()) and all(
            state.mode is RUN and not state.hold for state in self.corners
        )

    def _run_steady(self, row: int) -> list[EstimateBatch]:
        """Steady samples from ``row`` up to the next published batch, through ``run``."""
        assert self._next is not None
        every = self.config.publish_every
        to_publish = (-self._elapsed) % every  # samples before the one that publishes
        full = self._present[row : row + to_publish + 1].all(axis=1)
        length = int(full.size if full.all() else np.argmin(full))
        # Beyond the overdue ones, a sample goes only once it is complete: a full one is.
        k0 = self._next
        try:
            self.estimator.run(self._zu[row : row + length], self._zs[row : row + length])
        except InputError as err:
            raise StreamingNeeded(f"an estimator step failed: {err}") from err
        k_last = k0 + length - 1
        for c, state in enumerate(self.corners):
            state.last_k = k_last
            state.last_u = float(self._zu[row + length - 1, c])
            state.adapted += length
            state.timed_out = False
            state.sensor_fault = False
        self.counters.samples += length
        publish = length == to_publish + 1
        self._elapsed += length
        self._next = k_last + 1
        return [self._make_batch(k_last)] if publish else []

    def _process_one(self, row: int) -> EstimateBatch | None:
        """One sample through the pipeline's own ``_process``, with what it may bridge from."""
        assert self._next is not None
        k = self._next
        sample = self._sample(row)
        if not all(sample.present):
            for j in range(1, self.limits.bridge + 1):
                if row + j < self._present.shape[0] and self._present[row + j].any():
                    self._buffer[k + j] = self._sample(row + j)
        try:
            return self._process(k, sample)
        finally:
            self._buffer.clear()

    def _sample(self, row: int) -> BufferedSample:
        present = self._present[row].tolist()
        return BufferedSample(present, self._zu[row].tolist(), self._zs[row].tolist(), sum(present))
