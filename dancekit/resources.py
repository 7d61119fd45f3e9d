"""Files shipped inside the package, read through :mod:`importlib.resources`.

The JSON schemas (``dancekit/schemas/``) and the built-in genre packs
(``dancekit/genres/``) travel in the wheel as package data, so an installed
dancekit finds them wherever it was installed, not relative to a checkout.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import DancekitError


def package_path(*parts: str) -> Path:
    """The file system path of ``dancekit/<parts...>`` as installed.

    dancekit is installed as files (a wheel or a checkout), not imported from
    a zip, so the resource is a real path; a missing one means a broken
    install.
    """
    path = Path(str(resources.files("dancekit").joinpath(*parts)))
    if not path.exists():
        raise DancekitError(f"{path}: a file dancekit ships is missing; reinstall dancekit "
                            "(pip install --force-reinstall dancekit)")
    return path


def schema_path(name: str) -> Path:
    """Path of the shipped JSON schema ``name`` (e.g. ``pack.schema.json``)."""
    return package_path("schemas", name)


def bundled_packs_dir() -> Path:
    """The folder of the built-in genre packs (``dancekit/genres``)."""
    return package_path("genres")
