"""A single-writer seqlock in a float64 array: how records cross between Python and
a compiled servo loop without a lock the loop could wait on.

Layout: ``block[0]`` is the sequence word, ``block[1:]`` the record. The writer makes
the word odd, writes the record, makes it even again (fences between); a reader
copies the record between two reads of the word and keeps the copy only if both
reads agree and are even. The reader never waits: after ``tries`` torn reads it
gives up for this cycle and keeps what it had (a command is then taken one servo
cycle later). Sequence numbers are exact in a float64 up to 2^53 writes.

Both sides are compiled (``nogil``): a Python caller pays one call, and the fences
are real on any CPU. *Single writer*: a block written from several Python threads
is written under :class:`WriterLock` (Python threads only; the servo loop never
takes it).
"""

from __future__ import annotations

import threading

import numpy as np
from numba import njit

from lbg_net.control.servo.machine import fence

#: index of the sequence word
SEQ = 0


def new_block(n_fields: int) -> np.ndarray:
    """A zeroed block for a record of ``n_fields`` float64 (sequence 0: nothing written)."""
    return np.zeros(1 + n_fields)


@njit(nogil=True, cache=True)
def seqlock_write(block, record):
    """Publish ``record`` (len(block) - 1 values) into ``block``; one writer at a time."""
    seq = block[SEQ]
    block[SEQ] = seq + 1.0
    fence()
    for i in range(record.size):
        block[1 + i] = record[i]
    fence()
    block[SEQ] = seq + 2.0


@njit(nogil=True, cache=True)
def seqlock_read(block, out, tries):
    """Copy the record into ``out``; returns its (even) sequence number, or -1.0 if
    every one of ``tries`` attempts overlapped a write (``out`` is then garbage)."""
    for _ in range(tries):
        s1 = block[SEQ]
        fence()
        if s1 % 2.0 != 0.0:
            continue
        for i in range(out.size):
            out[i] = block[1 + i]
        fence()
        if block[SEQ] == s1:
            return s1
    return -1.0


class WriterLock:
    """Serialises the Python threads that write one block (bus callbacks may run on
    several threads); the compiled reader never touches it."""

    def __init__(self, block: np.ndarray):
        self.block = block
        self._lock = threading.Lock()

    def write(self, record: np.ndarray) -> None:
        with self._lock:
            seqlock_write(self.block, record)


def read_latest(block: np.ndarray, out: np.ndarray, tries: int = 1000) -> float:
    """Python-side read of a block the servo loop writes: retries up to ``tries`` times
    (a write takes well under a microsecond); returns the sequence number, or -1.0."""
    return float(seqlock_read(block, out, tries))
