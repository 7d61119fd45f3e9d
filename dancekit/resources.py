"""Files shipped inside the package, read through :mod:`importlib.resources`.

The JSON schemas (``dancekit/schemas/``) and the built-in genre packs
(``dancekit/genres/``) travel in the wheel as package data, so an installed
dancekit finds them wherever it was installed, not relative to a checkout.
"""
from __future__ import annotations

import json
from functools import lru_cache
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


def load_schema(name: str) -> dict:
    """The shipped JSON schema ``name`` (e.g. ``pack.schema.json``), parsed."""
    return json.loads(schema_path(name).read_text())


@lru_cache(maxsize=8)
def schema_validator(name: str):
    """A jsonschema validator of the shipped schema ``name``, built once per process
    (``jsonschema.validate`` re-checks the schema itself on every call); it names what is
    wrong where :func:`schema_accepts` does not pass an object."""
    import jsonschema

    schema = load_schema(name)
    return jsonschema.validators.validator_for(schema)(schema)


@lru_cache(maxsize=8)
def compiled_schema(name: str):
    """jsonschema-rs's compiled validator of the shipped schema ``name`` (:func:`schema_accepts`)."""
    import jsonschema_rs

    return jsonschema_rs.validator_for(load_schema(name))


def schema_problem(name: str, obj) -> tuple[str, str, int] | None:
    """None when ``obj`` is valid against the shipped schema ``name``, else
    ``(location, message, count)``: where the most telling problem is (a JSON path,
    ``(top)`` for the object itself), what the schema expects there, and how many
    problems there are. The compiled check first (:func:`schema_accepts`); jsonschema
    only for an object it does not pass."""
    if schema_accepts(name, obj):
        return None
    from jsonschema.exceptions import best_match

    errors = list(schema_validator(name).iter_errors(obj))
    e = best_match(errors)
    if e is None:
        return None
    return "/".join(str(p) for p in e.absolute_path) or "(top)", e.message, len(errors)


def schema_accepts(name: str, obj) -> bool:
    """True when ``obj`` is valid against the shipped schema ``name`` by the compiled check.

    Only a fast accept: False (not valid, a value that is not plain JSON such as a numpy
    scalar) sends the caller to jsonschema, which names the
    problem. It is tens of times faster than jsonschema on a long song's markers (1,000
    beats and segments: 2.5 ms against 66 ms on one run here), and it spares a fresh
    process jsonschema's import (~0.1 s)."""
    if not _plain_json(obj):
        return False
    fast = compiled_schema(name)
    try:
        return bool(fast.is_valid(obj))
    except (TypeError, ValueError):
        return False


def _plain_json(obj) -> bool:
    """True when ``obj``'s containers are only dicts with string keys and lists (jsonschema-rs
    reads a tuple as an array, where jsonschema says it is not one)."""
    stack = [obj]
    while stack:
        x = stack.pop()
        if isinstance(x, dict):
            if not all(isinstance(k, str) for k in x):
                return False
            stack.extend(v for v in x.values() if isinstance(v, (dict, list, tuple)))
        elif isinstance(x, list):
            stack.extend(v for v in x if isinstance(v, (dict, list, tuple)))
        elif isinstance(x, tuple):
            return False
    return True
