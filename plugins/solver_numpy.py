"""The reference solver: numpy, one thread, vectorised over motion segments per step.

Dense step: ``min over a of H[a] + L[a, :]`` as one ``(w, w)`` broadcast and
``argmin`` (lowest index on ties); sparse step: a gather over the CSR in-edges
and ``np.minimum.reduceat``. See :func:`dancekit.solve.forward_pass_numpy`.
"""
from __future__ import annotations

from dancekit.hookspecs import hookimpl
from dancekit.plugins import ForwardPassSolver
from dancekit.solve import forward_pass_numpy


class NumpySolver(ForwardPassSolver):
    """Reference DP in numpy (float32 accumulation, single-threaded)."""

    name = "numpy"
    description = "reference dynamic programme in numpy (single thread)"
    forward_pass = staticmethod(forward_pass_numpy)


@hookimpl
def dancekit_solvers():
    return [NumpySolver()]
