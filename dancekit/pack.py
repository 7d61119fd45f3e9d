"""Genre packs: a folder with ``pack.json`` and .npz arrays, loaded safely.

This module owns the manifest (schema, digest, semantic checks), the files
table, finding packs and loading them; the arrays' layout and checks live in
:mod:`dancekit.pack_arrays`.

Loading a pack never executes code from it: arrays are read with
``allow_pickle=False``, the learner is rebuilt from JSON parameters and
arrays by the learner plugin named in the manifest, the manifest is
validated against ``dancekit/schemas/pack.schema.json``, and every file's size and
sha256 must match the manifest.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .errors import ArgumentError, PackError, PackIntegrityError
from .pack_arrays import (ARRAY_FILES, FeatureArrays, GraphArrays, LibraryArrays, check_pack_arrays, read_pack_arrays,
                          write_pack_arrays)
from .resources import schema_problem
from .storage import sha256_of

FORMAT = "dancekit-pack"
FORMAT_VERSION = 1
MANIFEST = "pack.json"


def manifest_digest(manifest: dict) -> str:
    """sha256 of the manifest's canonical JSON (sorted keys, no spaces) without its ``digest``.

    The manifest lists every file's sha256, so the digest covers the whole
    pack: any edit of pack.json or of a file changes it.
    """
    body = {k: v for k, v in manifest.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def sign_manifest(manifest: dict) -> dict:
    """The manifest with its ``digest`` (:func:`manifest_digest`), as :func:`write_pack` stores it."""
    return dict(manifest, digest=manifest_digest(manifest))


@dataclass
class GenrePack:
    """A loaded genre pack.

    Attributes
    ----------
    manifest : dict, the validated pack.json
    library : :class:`dancekit.pack_arrays.LibraryArrays`, the takes' motion and the segment table
    features : :class:`dancekit.pack_arrays.FeatureArrays`, per-segment features and descriptors
    graph : :class:`dancekit.pack_arrays.GraphArrays`, the motion graph (dense or sparse)
    model : the learner, rebuilt from JSON + arrays
    path : Path or None
    """

    manifest: dict
    library: LibraryArrays
    features: FeatureArrays
    graph: GraphArrays
    model: object = None
    path: Path | None = None
    extra: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.manifest["name"]

    @property
    def genre(self) -> str:
        return self.manifest["genre"]

    @property
    def selected(self) -> np.ndarray:
        return np.asarray(self.manifest["selected_coefficients"], dtype=np.int64)

    @property
    def n_segments(self) -> int:
        """Graph nodes (the segments the DP chooses among)."""
        return self.graph.n_nodes

    @property
    def skeleton(self):
        """The pack's rig, a :class:`dancekit.skeleton.Skeleton`."""
        from .skeleton import Skeleton

        return Skeleton.from_dict(self.manifest["rig"]["skeleton"])

    @property
    def graph_kind(self) -> str:
        """``dense`` (``graph.costs``, every pair) or ``sparse`` (``graph.edge_costs``
        of the kept edges only: a kNN graph of a large library)."""
        return str(self.manifest["graph"].get("kind", "dense"))

    def successor_nodes(self) -> np.ndarray:
        """``(W,)`` each graph node's natural successor node in its take, -1 where none."""
        from .graph import successor_nodes

        return successor_nodes(self.graph.nodes, self.library.segment_take, self.library.segment_frames)

    def edge_list(self, next_node: np.ndarray | None = None):
        """The graph as a :class:`dancekit.graph.EdgeList`: kept edges with their costs and
        each node's natural successor (for a dense pack, the kept edges of ``costs``);
        ``next_node`` is :meth:`successor_nodes` when the caller has it already."""
        from .graph import EdgeList

        G = self.graph
        src = np.asarray(G.edge_sources, dtype=np.int64)
        dst = np.asarray(G.edge_targets, dtype=np.int64)
        costs = G.edge_costs if self.graph_kind == "sparse" else G.costs[src, dst]
        nxt = self.successor_nodes() if next_node is None else next_node
        return EdgeList(self.n_segments, src, dst, np.asarray(costs, dtype=np.float32), nxt)


def _validate_manifest(manifest: dict, where: str):
    problem = schema_problem("pack.schema.json", manifest)
    if problem is not None:
        loc, message, _ = problem
        raise PackError(f"{where}: manifest is invalid at {loc}: {message}; rebuild the pack "
                        "with `dancekit build-pack`") from None


def write_pack(out_dir, manifest: dict, library: LibraryArrays, features: FeatureArrays, graph: GraphArrays,
               model_json: dict, model_arrays: dict[str, np.ndarray]) -> Path:
    """Write a pack atomically: into a temporary sibling folder, then rename.

    Parameters
    ----------
    out_dir : folder to create (replaced if it holds a pack)
    manifest : pack.json content without the ``files`` table
    library, features, graph : the pack's arrays (:mod:`dancekit.pack_arrays`)
    model_json, model_arrays : the learner's state (``to_state()``: JSON parameters and arrays)
    """
    out = Path(out_dir)
    if out.exists() and not (out / MANIFEST).exists() and any(out.iterdir()):
        raise PackError(f"{out}: exists and is not a pack; choose an empty or new --out folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        files = {}
        write_pack_arrays(tmp, library, features, graph, model_arrays)
        (tmp / "model.json").write_text(json.dumps(model_json, indent=1, sort_keys=True))
        for f in sorted(p for p in tmp.iterdir()):
            files[f.name] = {"sha256": sha256_of(f), "bytes": f.stat().st_size}
        manifest = sign_manifest(dict(manifest, files=files, format=FORMAT, format_version=FORMAT_VERSION,
                                      dancekit_version=__version__))
        _validate_manifest(manifest, str(out))
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1))
        os.chmod(tmp, 0o755)  # mkdtemp makes it private; a pack is meant to be shared
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
            try:
                os.replace(tmp, out)
            except BaseException:
                os.replace(old, out)  # put the previous pack back
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def check_manifest(manifest: dict, where: str) -> None:
    """Semantic checks the schema cannot express: the rig's tables agree, the skeleton is a tree,
    the selected coefficients are distinct, the numbers are finite."""
    def bad(msg):
        raise PackError(f"{where}: {msg}; rebuild the pack with `dancekit build-pack`")

    sk = manifest["rig"]["skeleton"]
    J = len(sk["names"])
    if J == 0 or len(sk["parents"]) != J or len(sk["offsets"]) != J or len(set(sk["names"])) != J:
        bad("the rig's joint names, parents and offsets do not agree")
    if any(not (-1 <= p < j) for j, p in enumerate(sk["parents"])):
        bad("the rig's parents are not a tree listed root first")
    if not all(np.isfinite(v) for row in sk["offsets"] for v in row):
        bad("the rig's offsets are not finite")
    if not np.isfinite(manifest["fps"]):
        bad("fps is not finite")
    sel = manifest["selected_coefficients"]
    if len(set(sel)) != len(sel):
        bad("the selected coefficients repeat")
    for t in manifest["takes"]:
        sync = t.get("sync")
        if isinstance(sync, dict) and not all(isinstance(sync.get(k), (int, float)) and np.isfinite(sync[k])
                                              for k in ("scale", "offset_s")):
            bad(f"take {t['name']!r} has a sync without a finite scale and offset_s")
    names = [t["name"] for t in manifest["takes"]]
    if len(set(names)) != len(names):
        bad("two takes share a name")


def read_manifest(pack_dir) -> dict:
    d = Path(pack_dir)
    mpath = d / MANIFEST
    if not mpath.exists():
        raise PackError(f"{d}: no {MANIFEST}; this folder is not a genre pack")
    try:
        manifest = json.loads(mpath.read_text())
    except ValueError as e:
        raise PackIntegrityError(f"{mpath}: not valid JSON ({e}); the pack is truncated or altered, "
                                 "rebuild it") from None
    _validate_manifest(manifest, str(mpath))
    if manifest["format_version"] > FORMAT_VERSION:
        raise PackError(f"{d}: pack format {manifest['format_version']} is newer than this dancekit "
                        f"reads ({FORMAT_VERSION}); upgrade dancekit")
    try:
        digest = manifest_digest(manifest)
    except ValueError:  # NaN or infinity in pack.json
        digest = None
    if manifest.get("digest") != digest:
        raise PackIntegrityError(f"{mpath}: its digest does not match its content: pack.json was edited after "
                                 "the pack was built (or the pack predates digests); rebuild the pack with "
                                 "`dancekit build-pack` or reinstall it")
    check_manifest(manifest, str(mpath))
    return manifest


def verify_files(pack_dir, manifest: dict):
    """Raise :class:`PackIntegrityError` unless every file matches its checksum."""
    d = Path(pack_dir)
    allowed = set(ARRAY_FILES) | {"model.json", MANIFEST}
    for f in sorted(d.iterdir()):
        if f.is_symlink():
            raise PackIntegrityError(f"{f}: is a symbolic link; a pack holds its own files only, refused")
        if not f.name.startswith(".") and f.name not in allowed:
            raise PackIntegrityError(f"{f}: is not part of a pack (it holds {', '.join(sorted(allowed))}); "
                                     "remove it or rebuild the pack")
    for name, meta in manifest["files"].items():
        f = d / name
        if name not in ARRAY_FILES + ("model.json",):
            raise PackIntegrityError(f"{d}: manifest names an unexpected file {name!r}; rebuild the pack")
        if not f.is_file():
            raise PackIntegrityError(f"{f}: missing from the pack; reinstall or rebuild it")
        size = f.stat().st_size
        if size != meta["bytes"]:
            raise PackIntegrityError(f"{f}: is {size} bytes, the manifest says {meta['bytes']} "
                                     "(truncated or altered); reinstall or rebuild the pack")
        if sha256_of(f) != meta["sha256"]:
            raise PackIntegrityError(f"{f}: sha256 checksum does not match the manifest (altered); "
                                     "reinstall or rebuild the pack")
    for needed in ARRAY_FILES + ("model.json",):
        if needed not in manifest["files"]:
            raise PackIntegrityError(f"{d}: manifest lists no {needed}; rebuild the pack")


def load_pack(name_or_dir, plugins, with_model: bool = True) -> GenrePack:
    """Find, verify and load a pack by name or folder.

    ``plugins`` (a :class:`dancekit.plugins.PluginHost`) gives the packs' folders
    of plugins and the learner class that rebuilds the model from its stored
    state (JSON and arrays; a pack's content is never executed).
    """
    d = find_pack(name_or_dir, plugin_pack_dirs(plugins))
    manifest = read_manifest(d)
    verify_files(d, manifest)
    library, features, graph, model_arrays = read_pack_arrays(d)
    pack = GenrePack(manifest, library, features, graph, path=d)
    if with_model:
        try:
            model_json = json.loads((d / "model.json").read_text())
        except ValueError as e:
            raise PackIntegrityError(f"{d / 'model.json'}: not valid JSON ({e})") from None
        learner_cls = plugins.get("learner", manifest["learner"]["name"])
        pack.model = learner_cls.from_state(model_json, model_arrays)
    check_pack_arrays(manifest, library, features, graph, pack.model, rating_kind(manifest), d)
    return pack


def rating_kind(manifest: dict) -> str:
    """``descriptors`` or ``paper`` (packs from before the descriptor rating are ``paper``)."""
    r = manifest.get("rating")
    return r.get("kind", "paper") if isinstance(r, dict) else "paper"


def synthesis_defaults(manifest: dict) -> dict:
    """The pack's cross-validated ``lambda``, ``successor_cost`` and ``music_weight``, its
    ``beat_weight`` and the ``max_uses`` its balance was chosen with (packs before it:
    :data:`dancekit.defaults.DEFAULT_MAX_USES`)."""
    from .defaults import DEFAULT_LAMBDA, DEFAULT_MAX_USES

    r = manifest.get("rating") if isinstance(manifest.get("rating"), dict) else {}
    def num(k, d):
        v = r.get(k, d)
        return float(v) if isinstance(v, (int, float)) and np.isfinite(v) and v >= 0 else d
    from .solve import check_max_uses

    try:
        uses = check_max_uses(r.get("max_uses", DEFAULT_MAX_USES))
    except ArgumentError:  # the schema refuses it on load; a manifest given by hand reads as the default
        uses = DEFAULT_MAX_USES
    return {"lambda": num("lambda", DEFAULT_LAMBDA), "successor_cost": num("successor_cost", 0.0),
            "music_weight": num("music_weight", 0.0), "beat_weight": num("beat_weight", 0.0), "max_uses": uses}


# -- discovery -------------------------------------------------------------
def user_pack_dir() -> Path:
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "dancekit" / "packs"


def plugin_pack_dirs(plugins) -> list[Path]:
    """The pack folders the plugins of ``plugins`` (a PluginHost, or None) add; a broken plugin adds none."""
    try:
        return list(plugins.pack_dirs()) if plugins is not None else []
    except Exception:  # a broken plugin must not hide the other packs
        return []


def pack_search_path(extra_dirs=()) -> list[Path]:
    """Folders searched for packs, in order: DANCEKIT_PACKS, per-user, the built-in
    ``dancekit/genres``, then ``extra_dirs`` (the plugins', :func:`plugin_pack_dirs`)."""
    dirs = [Path(p) for p in os.environ.get("DANCEKIT_PACKS", "").split(os.pathsep) if p]
    from .resources import bundled_packs_dir

    dirs += [user_pack_dir(), bundled_packs_dir()]
    return dirs + [Path(d) for d in extra_dirs]


def list_packs(extra_dirs=()) -> list[dict]:
    """Every pack found on the search path (first of a name wins)."""
    seen, out = set(), []
    for base in pack_search_path(extra_dirs):
        if not base.is_dir():
            continue
        for d in sorted(base.iterdir()):
            if not (d / MANIFEST).exists():
                continue
            try:
                m = read_manifest(d)
                entry = {"name": m["name"], "genre": m["genre"], "path": str(d),
                         "segments": m["graph"]["nodes"], "takes": len(m["takes"]),
                         "learner": m["learner"]["name"]}
            except PackError as e:
                entry = {"name": d.name, "path": str(d), "error": str(e)}
            entry["shadowed"] = entry["name"] in seen
            seen.add(entry["name"])
            out.append(entry)
    return out


def find_pack(name_or_dir, extra_dirs=()) -> Path:
    """The folder of a pack given by folder or by name (searched on :func:`pack_search_path`)."""
    p = Path(name_or_dir)
    if (p / MANIFEST).exists():
        return p
    if p.exists() and p.is_dir() and os.sep in str(name_or_dir):
        raise PackError(f"{p}: no {MANIFEST}; this folder is not a genre pack")
    for base in pack_search_path(extra_dirs):
        cand = base / str(name_or_dir)
        if (cand / MANIFEST).exists():
            return cand
    known = sorted({e["name"] for e in list_packs(extra_dirs)})
    raise PackError(f"unknown pack {str(name_or_dir)!r}; known packs: {', '.join(known) or 'none'}. "
                    "Give a pack folder, set DANCEKIT_PACKS, or build one with `dancekit build-pack`")
