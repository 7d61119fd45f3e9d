"""The plugin manager and the provider base classes plugins implement.

Plugins are found through the ``dancekit`` entry-point group only; the
built-ins in ``dancekit_plugins`` are registered there like any third-party
plugin. A plugin that fails to import is recorded with its error and the
others keep working.
"""
from __future__ import annotations

import importlib.metadata as md
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import pluggy

from . import hookspecs
from .errors import PluginError

ENTRY_POINT_GROUP = "dancekit"

KIND_OF_HOOK = {
    "dancekit_importers": "importer",
    "dancekit_learners": "learner",
    "dancekit_solvers": "solver",
    "dancekit_exporters": "exporter",
    "dancekit_pack_dirs": "packs",
    "dancekit_methods": "method",
}


# -- provider base classes ------------------------------------------------
class Importer:
    """Reads capture files into Takes. Subclass and set ``name``."""

    name: str = ""
    description: str = ""

    def claims(self, path: Path) -> bool:  # pragma: no cover - interface
        """True when this importer can read ``path`` (file or folder)."""
        raise NotImplementedError

    def read(self, path: Path, **options) -> list:  # pragma: no cover - interface
        """Return a list of :class:`~dancekit.take.Take`."""
        raise NotImplementedError


class Exporter:
    """Writes a Motion and its beat markers. Subclass and set ``name``."""

    name: str = ""
    extensions: tuple[str, ...] = ()
    description: str = ""

    def write(self, motion, path: Path, markers: dict | None = None, **options) -> Path:  # pragma: no cover
        raise NotImplementedError


class Solver:
    """Solves the choreography dynamic programme. Subclass and set ``name``.

    ``solve_chain(scores, transitions, lam, start=None, end=None)`` solves one
    part: ``scores (n, w)`` float32, ``transitions`` a
    :class:`~dancekit.solve.Transitions`, ``start``/``end`` the fixed motion
    segment of the first/last music segment or None. It returns
    ``(path (n,) int, cost float)``. Pins and division segments are handled by
    :func:`dancekit.solve.solve`, which splits the music into parts.
    """

    name: str = ""
    description: str = ""

    def solve_chain(self, scores, transitions, lam, start=None, end=None):  # pragma: no cover
        raise NotImplementedError


class ForwardPassSolver(Solver):
    """A solver given by its forward relaxation alone; the DP around it is shared.

    Set ``forward_pass = staticmethod(fn)`` with ``fn(H0, weighted, R_steps) ->
    (H, back)`` as :func:`dancekit.solve.forward_pass_numpy`; ``solve_chain`` runs
    the one- or two-way DP (:func:`dancekit.solve.solve_chain_with`) with it.
    """

    @staticmethod
    def forward_pass(H0, weighted, R_steps):  # pragma: no cover
        raise NotImplementedError

    def solve_chain(self, scores, transitions, lam, start=None, end=None):
        from .solve import solve_chain_with  # solve imports nothing of this module

        return solve_chain_with(self.forward_pass, scores, transitions, lam, start=start, end=end)


class Learner:
    """A rating-function regressor. Subclass, set ``name``, follow sklearn's API.

    Besides ``fit(X, y)`` and ``predict(X)``, a learner implements
    ``to_state() -> (params: dict, arrays: dict[str, ndarray])`` and the
    classmethod ``from_state(params, arrays)``; the pack stores that state as
    JSON and .npz, never as a pickle. ``base_accuracies`` may hold per-base-
    learner cross-validated accuracies.
    """

    name: str = ""


class Method:
    """A choreography method for evaluation. ``choose(context) -> path``."""

    name: str = ""


# -- the manager ----------------------------------------------------------
@dataclass
class PluginInfo:
    name: str
    module: str
    distribution: str | None
    version: str | None
    kinds: list[str] = field(default_factory=list)
    error: str | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "module": self.module, "distribution": self.distribution,
                "version": self.version, "kinds": self.kinds, "error": self.error}


class PluginHost:
    """Loads the entry-point plugins once and answers provider queries."""

    def __init__(self, entry_points=None, extra_plugins=()):
        self.pm = pluggy.PluginManager("dancekit")
        self.pm.add_hookspecs(hookspecs)
        self.infos: list[PluginInfo] = []
        eps = entry_points if entry_points is not None else md.entry_points(group=ENTRY_POINT_GROUP)
        for ep in sorted(eps, key=lambda e: e.name):
            dist = getattr(ep, "dist", None)
            info = PluginInfo(ep.name, ep.value, dist.metadata["Name"] if dist else None,
                              dist.version if dist else None)
            try:
                plugin = ep.load()
                self.pm.register(plugin, name=ep.name)
                info.kinds = self._kinds(ep.name)
            except Exception as e:  # a broken plugin must not break the others
                info.error = f"{type(e).__name__}: {e}"
            self.infos.append(info)
        for name, plugin in extra_plugins:
            self.pm.register(plugin, name=name)
            self.infos.append(PluginInfo(name, getattr(plugin, "__name__", repr(plugin)), None, None,
                                         self._kinds(name)))

    def _kinds(self, name: str) -> list[str]:
        plugin = self.pm.get_plugin(name)
        kinds = []
        for hook, kind in KIND_OF_HOOK.items():
            impls = getattr(self.pm.hook, hook).get_hookimpls()
            if any(i.plugin is plugin for i in impls):
                kinds.append(kind)
        return kinds

    def _collect(self, hook: str) -> list[Any]:
        out = []
        for result in getattr(self.pm.hook, hook)():
            out.extend(result or [])
        return out

    def providers(self, kind: str) -> dict[str, Any]:
        hook = {v: k for k, v in KIND_OF_HOOK.items()}[kind]
        return {p.name: p for p in self._collect(hook)}

    def get(self, kind: str, name: str):
        found = self.providers(kind)
        if name not in found:
            known = ", ".join(sorted(found)) or "none installed"
            raise PluginError(f"unknown {kind} {name!r}; available: {known} (see `dancekit plugins`)")
        return found[name]

    def importers(self) -> list[Importer]:
        return list(self.providers("importer").values())

    def pack_dirs(self) -> list[Path]:
        return [Path(p) for p in self._collect("dancekit_pack_dirs")]


@lru_cache(maxsize=1)
def host() -> PluginHost:
    """The process-wide plugin host (entry points are read once)."""
    return PluginHost()
