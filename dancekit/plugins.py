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
    "dancekit_commands": "commands",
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
        """Return a list of :class:`~dancekit.take.Take`. ``with_audio=False`` among the
        options: leave the takes' music out (motion only)."""
        raise NotImplementedError

    def genre_hint(self, path: Path) -> str | None:
        """The genre the file or folder names (e.g. a Tang folder ``DANCE_W_1`` -> waltz), or None."""
        return None


class Exporter:
    """Writes a Motion and its beat markers. Subclass and set ``name`` and ``extensions``.

    ``extensions`` (e.g. ``(".glb", ".gltf")``) are the file suffixes it
    writes; ``synth --format`` and ``export --format`` take any of them
    without the dot. ``options`` names the keyword options ``write`` accepts
    beyond ``markers`` (the CLI passes only those, e.g. ``mesh``); a user sets
    them with ``--exporter-option NAME=VALUE`` on ``synth`` and ``export``,
    converted by ``option_types[NAME]`` (``bool``, ``int``, ``float`` or ``str``;
    ``str`` where not given). ``dancekit plugins`` lists them.
    """

    name: str = ""
    extensions: tuple[str, ...] = ()
    options: tuple[str, ...] = ()
    option_types: dict = {}
    description: str = ""

    def write(self, motion, path: Path, markers: dict | None = None, **options) -> Path:  # pragma: no cover
        """Write ``motion`` (a :class:`~dancekit.motion.Motion`) and ``markers`` to ``path`` atomically;
        return the path written."""
        raise NotImplementedError


class Solver:
    """Solves the choreography dynamic programme. Subclass and set ``name``.

    ``solve_chain(scores, transitions, lam, start=None, end=None)`` solves one
    part: ``scores (n, w)`` float32, ``transitions`` a
    :class:`~dancekit.solve.Transitions`, ``start``/``end`` the fixed motion
    segment of the first/last music segment or None. It returns
    ``(path (n,) int, cost float)``. Pins and division segments are handled by
    :func:`dancekit.solve.solve`, which splits the music into parts. A solver
    that also takes ``phrase_starts`` (music segments of the part) and
    ``phrase_transitions`` (a Transitions with the same edges) uses those
    costs for the transitions into the phrase starts; :class:`ForwardPassSolver`
    does.
    """

    name: str = ""
    description: str = ""

    def solve_chain(self, scores, transitions, lam, start=None, end=None):  # pragma: no cover
        raise NotImplementedError

    def plan(self, relaxations: float | None) -> None:
        """Told before a solve how much work the caller may still ask of this solver in
        the problem at hand, this solve's included: ``relaxations`` (steps x w^2 on a
        dense graph, steps x edges on a sparse one; :func:`dancekit.solve.solve_varied`
        runs up to 8 rounds of one chain), or None when that problem is done. A solver
        with a start-up cost may use it to tell whether paying that cost is worth it
        (the cpu solver's kernels); the results must not depend on it. Ignored here."""


class ForwardPassSolver(Solver):
    """A solver given by its forward relaxation alone; the DP around it is shared.

    Set ``forward_pass = staticmethod(fn)`` with ``fn(H0, weighted, R_steps) ->
    (H, back)`` as :func:`dancekit.solve.forward_pass_numpy`; ``solve_chain`` runs
    the one- or two-way DP (:func:`dancekit.solve.solve_chain_with`) with it.
    """

    @staticmethod
    def forward_pass(H0, weighted, R_steps):  # pragma: no cover
        raise NotImplementedError

    def solve_chain(self, scores, transitions, lam, start=None, end=None, phrase_starts=(),
                    phrase_transitions=None):
        from .solve import solve_chain_with  # solve imports nothing of this module

        return solve_chain_with(self.forward_pass, scores, transitions, lam, start=start, end=end,
                                phrase_starts=phrase_starts, phrase_transitions=phrase_transitions)


class Learner:
    """A rating-function regressor. Subclass, set ``name``, follow sklearn's API.

    A learner is a class; the host instantiates it (``cls(**params)``).
    Besides ``fit(X, y)`` and ``predict(X)``, it implements
    ``to_state() -> (params: dict, arrays: dict[str, ndarray])`` and the
    classmethod ``from_state(params, arrays)``; the pack stores that state as
    JSON and .npz, never as a pickle. ``base_accuracies`` may hold per-base-
    learner cross-validated accuracies; ``base_factories(seed)`` may name the
    base regressors it combines (their accuracies are reported).
    """

    name: str = ""
    description: str = ""
    #: True when ``predict`` is affine in ``X`` (:meth:`linear_coefficients` gives it once
    #: fitted). The descriptor rating's ``rank`` objective then centres the descriptors of
    #: each music segment's rows as well as their labels
    #: (:func:`dancekit.rating.within_groups`).
    linear: bool = False

    def fit(self, X, y):  # pragma: no cover - interface
        """Fit on ``X (N, K)`` float, labels ``y (N,)`` in [0, 1] (with the descriptor rating's
        ``rank`` objective, each music segment's labels moved about the overall mean, which
        can leave [0, 1] by as much as they spread); return self."""
        raise NotImplementedError

    def predict(self, X):  # pragma: no cover - interface
        """Predicted labels ``(N,)`` for ``X (N, K)``."""
        raise NotImplementedError

    def linear_coefficients(self):
        """``(coef (K,), intercept)`` when ``predict(X)`` is exactly ``X @ coef + intercept``, else None.

        A learner that gives them lets the host rate every (music, library)
        segment pair in closed form over the ``(n, W)`` grid instead of
        building the ``(n * W, K)`` descriptor table and calling :meth:`predict`
        (the same figures, a fraction of the time and memory at large ``W``).
        """
        return None

    def to_state(self):  # pragma: no cover - interface
        """``(params: dict, arrays: dict[str, ndarray])``: JSON-able parameters and arrays."""
        raise NotImplementedError

    @classmethod
    def from_state(cls, params, arrays):  # pragma: no cover - interface
        """The fitted learner back from :meth:`to_state`'s output."""
        raise NotImplementedError

    @staticmethod
    def base_factories(random_state: int = 0) -> dict:
        """Named base regressors (name -> callable making one), for their accuracies; none by default."""
        return {}


class Method:
    """A choreography method for evaluation. ``choose(context) -> path``.

    ``context`` is a :class:`dancekit.methods.ChoreographyContext`; the path
    is one graph node per music segment, ``(n,)`` int. ``stochastic``
    methods are averaged over several seeded walks; ``needs_capture``
    methods read the captured dance (references only).
    """

    name: str = ""
    description: str = ""
    stochastic: bool = False
    respects_graph: bool = False
    needs_capture: bool = False

    def choose(self, context):  # pragma: no cover - interface
        raise NotImplementedError


#: What each kind of provider must have: attributes, and methods it must define itself.
CONTRACTS = {
    "importer": (Importer, ("claims", "read")),
    "exporter": (Exporter, ("write",)),
    "solver": (Solver, ("solve_chain",)),
    "learner": (Learner, ("fit", "predict", "to_state", "from_state")),
    "method": (Method, ("choose",)),
}


def contract_problems(kind: str, provider) -> list[str]:
    """What ``provider`` (an object, or a class for learners) lacks of its kind's contract."""
    base, methods = CONTRACTS[kind]
    problems = []
    name = getattr(provider, "name", None)
    if not isinstance(name, str) or not name:
        problems.append("no name")
    for m in methods:
        f = getattr(provider, m, None)
        if not callable(f) or getattr(f, "__func__", f) is getattr(getattr(base, m), "__func__", getattr(base, m)):
            problems.append(f"no {m}()")
    if kind == "exporter":
        ext = getattr(provider, "extensions", ())
        if not ext or not all(isinstance(e, str) and e.startswith(".") and len(e) > 1 for e in ext):
            problems.append("no extensions (file suffixes like '.glb')")
        opts = getattr(provider, "options", ())
        types = getattr(provider, "option_types", {}) or {}
        if not isinstance(opts, (tuple, list)) or not all(isinstance(o, str) and o for o in opts):
            problems.append("options that are not a tuple of names")
        elif not isinstance(types, dict) or any(k not in opts or v not in (bool, int, float, str)
                                                for k, v in types.items()):
            problems.append("option_types that are not bool/int/float/str of its declared options")
    return problems


# -- the manager ----------------------------------------------------------
@dataclass
class PluginInfo:
    name: str
    module: str
    distribution: str | None
    version: str | None
    kinds: list[str] = field(default_factory=list)
    error: str | None = None
    origin: str | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "module": self.module, "distribution": self.distribution,
                "version": self.version, "kinds": self.kinds, "error": self.error, "origin": self.origin}


#: Restricts which third-party plugins load: a comma-separated list of entry-point
#: names (empty: none). dancekit's own plugins always load. Unset: all load.
LOAD_PLUGINS_ENV = "DANCEKIT_LOAD_PLUGINS"
BUILTIN_DISTRIBUTION = "dancekit"


class PluginHost:
    """Loads the entry-point plugins once and answers provider queries.

    Every provider a plugin returns is checked against its kind's contract
    (:data:`CONTRACTS`) when the plugin registers; a plugin with a provider
    that breaks it is unregistered and listed with the problem.
    """

    def __init__(self, entry_points=None, extra_plugins=(), load_only: str | None = None):
        import os

        self.pm = pluggy.PluginManager("dancekit")
        self.pm.add_hookspecs(hookspecs)
        self.infos: list[PluginInfo] = []
        eps = entry_points if entry_points is not None else md.entry_points(group=ENTRY_POINT_GROUP)
        load_only = os.environ.get(LOAD_PLUGINS_ENV) if load_only is None else load_only
        allowed = None if load_only is None else {n.strip() for n in load_only.split(",") if n.strip()}
        for ep in sorted(eps, key=lambda e: e.name):
            dist = getattr(ep, "dist", None)
            dist_name = dist.metadata["Name"] if dist else None
            info = PluginInfo(ep.name, ep.value, dist_name, dist.version if dist else None)
            self.infos.append(info)
            if allowed is not None and dist_name != BUILTIN_DISTRIBUTION and ep.name not in allowed:
                info.error = f"not loaded: not named in {LOAD_PLUGINS_ENV}"
                continue
            try:
                plugin = ep.load()
                self.pm.register(plugin, name=ep.name)
            except Exception as e:  # a broken plugin must not break the others
                info.error = f"{type(e).__name__}: {e}"
                continue
            info.origin = getattr(plugin, "__file__", None)
            self._admit(ep.name, plugin, info)
        for name, plugin in extra_plugins:
            info = PluginInfo(name, getattr(plugin, "__name__", repr(plugin)), None, None,
                              origin=getattr(plugin, "__file__", None))
            self.infos.append(info)
            self.pm.register(plugin, name=name)
            self._admit(name, plugin, info)

    def _admit(self, name: str, plugin, info: PluginInfo) -> None:
        """Check every provider of a registered plugin; unregister it when one breaks its contract."""
        problems = []
        for hook, kind in KIND_OF_HOOK.items():
            if kind not in CONTRACTS:
                continue
            for impl in getattr(self.pm.hook, hook).get_hookimpls():
                if impl.plugin is not plugin:
                    continue
                try:
                    provided = impl.function() or []
                except Exception as e:
                    problems.append(f"{hook}() raised {type(e).__name__}: {e}")
                    continue
                for p in provided:
                    bad = contract_problems(kind, p)
                    if bad:
                        label = getattr(p, "name", None) or getattr(p, "__name__", None) or repr(p)
                        problems.append(f"{kind} {label!r}: " + ", ".join(bad))
        if problems:
            self.pm.unregister(plugin)
            info.error = ("breaks the provider contract (dancekit.plugins): " + "; ".join(problems)
                          + f"; fix plugin {name!r} or uninstall it")
            return
        info.kinds = self._kinds(name)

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

    def importer_for(self, path, name: str | None = None) -> Importer:
        """The importer of ``path``: the one named, else the first plugin's answer to
        the ``dancekit_importer_for`` hook, else the first importer that claims it."""
        from .errors import MotionFormatError

        if name:
            return self.get("importer", name)
        p = Path(path)
        found = self.pm.hook.dancekit_importer_for(path=p)
        if found is not None:
            bad = contract_problems("importer", found)
            if bad:
                raise PluginError(f"the importer answered for {p} breaks the provider contract: "
                                  + ", ".join(bad) + "; fix or uninstall the plugin that gave it")
            return found
        for imp in self.importers():
            if imp.claims(p):
                return imp
        names = ", ".join(sorted(self.providers("importer"))) or "none"
        raise MotionFormatError(f"{p}: no importer reads this (importers: {names}); "
                                "give a .bvh file or a Tang take folder, or name one with --importer")

    def formats(self) -> dict[str, Exporter]:
        """Clip formats (file suffixes without the dot) -> the exporter writing them
        (first by exporter name where two claim one)."""
        out: dict[str, Exporter] = {}
        exporters = self.providers("exporter")
        for name in sorted(exporters):
            for ext in exporters[name].extensions:
                out.setdefault(ext.lstrip(".").lower(), exporters[name])
        return out

    def exporter_for(self, fmt: str) -> Exporter:
        """The exporter of clip format ``fmt`` (a suffix without the dot, e.g. ``glb``)."""
        found = self.formats()
        key = str(fmt).lstrip(".").lower()
        if key not in found:
            known = ", ".join(sorted(found) + ["npz"])
            raise PluginError(f"unknown clip format {fmt!r}; available: {known} (see `dancekit plugins`)")
        return found[key]

    def pack_dirs(self) -> list[Path]:
        return [Path(p) for p in self._collect("dancekit_pack_dirs")]


@lru_cache(maxsize=1)
def host() -> PluginHost:
    """The process-wide plugin host (entry points are read once)."""
    return PluginHost()
