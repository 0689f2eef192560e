"""The condensing kernels (the C++ core or its NumPy twin) with the time spent in them accumulated, for the
iteration's timing split (linearize, assemble, solve, other)."""

from __future__ import annotations

import time


class TimedKernels:
    """The condensing kernels (C++ core or NumPy twin), with the time spent in them accumulated."""

    def __init__(self, module):
        self._module, self.seconds = module, 0.0

    def __getattr__(self, name):
        return self._timed(getattr(self._module, name))

    def _timed(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        return timed

    def bind(self, name: str, *args, **kwargs):
        """A kernel bound once to fixed buffers (``module.<name>(...)``), each of its calls timed."""
        return self._timed(getattr(self._module, name)(*args, **kwargs))
