"""Every hook a dancekit plugin can implement.

A plugin is a plain module (or object) with functions decorated by
``dancekit.hookimpl`` and registered in the ``dancekit`` entry-point group of
its distribution's metadata, e.g. in ``pyproject.toml``::

    [project.entry-points.dancekit]
    myformat = "my_package.my_plugin"

The built-in plugins in ``dancekit_plugins`` are registered exactly this way.
Each hook returns a list of provider objects; the host collects the lists of
all plugins. The provider classes (:class:`dancekit.plugins.Importer`,
``Learner``, ``Solver``, ``Exporter``, ``Method``) document what each
provider must offer.
"""
from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("dancekit")
hookimpl = pluggy.HookimplMarker("dancekit")


@hookspec
def dancekit_importers():
    """Return a list of :class:`~dancekit.plugins.Importer` objects.

    An importer claims paths it can read (``claims(path) -> bool``) and turns
    them into :class:`~dancekit.take.Take` objects on the canonical rig
    (``read(path, **options) -> list[Take]``). Kind: ``importer``.
    """


@hookspec(firstresult=True)
def dancekit_importer_for(path):
    """Return the :class:`~dancekit.plugins.Importer` that reads ``path``
    (a ``pathlib.Path``, file or folder), or None to let the next plugin answer.

    The first plugin that answers wins; the host then falls back to asking
    each listed importer's ``claims(path)`` (plugins that implement only
    :func:`dancekit_importers`).
    """


@hookspec
def dancekit_commands(app):
    """Add commands to the ``dancekit`` command line.

    ``app`` is its ``typer.Typer``: register with ``@app.command("name")``,
    options as typer parameters. A command may not take the name of one of
    dancekit's own (the plugin's commands are then refused, and ``dancekit
    plugins`` says why). Kind: ``commands``.
    """


@hookspec
def dancekit_learners():
    """Return a list of :class:`~dancekit.plugins.Learner` subclasses.

    A learner is a scikit-learn style regressor on correlation coefficients
    ``X (N, K)`` with labels ``y (N,)`` in [0, 1] (``fit``/``predict``) that can
    save itself as JSON plus arrays, never as a pickle. Kind: ``learner``.
    """


@hookspec
def dancekit_solvers():
    """Return a list of :class:`~dancekit.plugins.Solver` objects.

    A solver minimises ``sum_j R[j, u_j] + lam * sum_j T[u_{j-1}, u_j]`` over
    paths ``u`` with pinned entries, exactly; every solver returns the same
    optimum. A solver that only brings its own relaxation step subclasses
    :class:`~dancekit.plugins.ForwardPassSolver` and sets ``forward_pass``.
    Kind: ``solver``.
    """


@hookspec
def dancekit_exporters():
    """Return a list of :class:`~dancekit.plugins.Exporter` objects.

    An exporter writes a :class:`~dancekit.motion.Motion` plus beat markers to
    a file format (``write(motion, path, markers, **options) -> Path``).
    Kind: ``exporter``.
    """


@hookspec
def dancekit_pack_dirs():
    """Return a list of folders (``pathlib.Path``) that hold genre packs.

    They are searched after ``DANCEKIT_PACKS``, the per-user folder and the
    bundled ``dancekit/genres/``. Kind: ``packs``.
    """


@hookspec
def dancekit_methods():
    """Return a list of choreography methods (:class:`~dancekit.plugins.Method`).

    A method picks a motion-segment path for a piece of music from a pack's
    library; ``dancekit eval`` compares them. Kind: ``method``.
    """
