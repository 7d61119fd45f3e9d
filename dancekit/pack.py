"""Genre packs: a folder with ``pack.json`` and .npz arrays, loaded safely.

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
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import __version__
from .errors import PackError, PackIntegrityError
from .storage import sha256_of

FORMAT = "dancekit-pack"
FORMAT_VERSION = 1
MANIFEST = "pack.json"
ARRAY_FILES = ("library.npz", "features.npz", "graph.npz", "model.npz")


def write_npz(path: Path, arrays: dict[str, np.ndarray]):
    """A compressed .npz with fixed zip timestamps, so equal arrays give equal bytes."""
    import io
    import zipfile

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key in sorted(arrays):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arrays[key]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


def load_schema(name: str) -> dict:
    from .resources import schema_path

    return json.loads(schema_path(name).read_text())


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


#: Bounds on what a pack's .npz members may unpack to (checked before any is read).
MAX_MEMBER_BYTES = 2 << 30
MAX_PACK_BYTES = 4 << 30
MAX_BYTES_ENV = "DANCEKIT_MAX_PACK_BYTES"


@dataclass
class GenrePack:
    """A loaded genre pack.

    Attributes
    ----------
    manifest : dict, the validated pack.json
    library : dict of arrays (take motions, segment table)
    features : dict of arrays (motion features of segments, normalisers)
    graph : dict of arrays (transition costs, kept nodes and edges)
    model : the learner, rebuilt from JSON + arrays
    path : Path or None
    """

    manifest: dict
    library: dict
    features: dict
    graph: dict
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
        return int(len(self.graph["nodes"]))

    @property
    def graph_kind(self) -> str:
        """``dense`` (``graph["costs"]``, every pair) or ``sparse`` (``graph["edge_costs"]``
        of the kept edges only: a kNN graph of a large library)."""
        return str(self.manifest["graph"].get("kind", "dense"))

    def edge_list(self):
        """The graph as a :class:`dancekit.graph.EdgeList`: kept edges with their costs and
        each node's natural successor (for a dense pack, the kept edges of ``costs``)."""
        from .graph import EdgeList, successor_nodes

        G = self.graph
        src = np.asarray(G["edge_sources"], dtype=np.int64)
        dst = np.asarray(G["edge_targets"], dtype=np.int64)
        costs = G["edge_costs"] if self.graph_kind == "sparse" else G["costs"][src, dst]
        nxt = successor_nodes(G["nodes"], self.library["segment_take"], self.library["segment_frames"])
        return EdgeList(self.n_segments, src, dst, np.asarray(costs, dtype=np.float32), nxt)


@lru_cache(maxsize=4)
def schema_validator(name: str):
    """A jsonschema validator of the shipped schema ``name``, built once per process
    (``jsonschema.validate`` re-checks the schema itself on every call)."""
    import jsonschema

    schema = load_schema(name)
    return jsonschema.validators.validator_for(schema)(schema)


def _validate_manifest(manifest: dict, where: str):
    from jsonschema.exceptions import best_match

    e = best_match(schema_validator("pack.schema.json").iter_errors(manifest))
    if e is not None:
        loc = "/".join(str(p) for p in e.absolute_path) or "(top)"
        raise PackError(f"{where}: manifest is invalid at {loc}: {e.message}; rebuild the pack "
                        "with `dancekit build-pack`") from None


def write_pack(out_dir, manifest: dict, arrays: dict[str, dict[str, np.ndarray]], model_json: dict) -> Path:
    """Write a pack atomically: into a temporary sibling folder, then rename.

    Parameters
    ----------
    out_dir : folder to create (replaced if it holds a pack)
    manifest : pack.json content without the ``files`` table
    arrays : file name (one of ``ARRAY_FILES``) -> dict of arrays
    model_json : the learner's JSON parameters (model.json)
    """
    out = Path(out_dir)
    if out.exists() and not (out / MANIFEST).exists() and any(out.iterdir()):
        raise PackError(f"{out}: exists and is not a pack; choose an empty or new --out folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        files = {}
        for name, arrs in arrays.items():
            if name not in ARRAY_FILES:
                raise ValueError(f"unexpected pack file {name}")
            for k, v in arrs.items():
                if np.asarray(v).dtype == object:
                    raise ValueError(f"array {name}:{k} has dtype object; packs hold no pickles")
            write_npz(tmp / name, arrs)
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


def _read_npz(path: Path) -> dict:
    with open(path, "rb") as f:
        head = f.read(4)
    if head[:1] == b"\x80":
        raise PackError(f"{path}: is a Python pickle; packs never hold pickles and this one is "
                        "refused without loading it. Rebuild the pack with `dancekit build-pack`")
    if head != b"PK\x03\x04":
        raise PackIntegrityError(f"{path}: is not an .npz archive; rebuild the pack")
    check_npz_members(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as e:
        raise PackError(f"{path}: holds object arrays (pickled data), refused ({e}); rebuild the pack") from None
    except Exception as e:
        raise PackIntegrityError(f"{path}: unreadable ({type(e).__name__}: {e}); rebuild the pack") from None


def _byte_limits() -> tuple[int, int]:
    v = os.environ.get(MAX_BYTES_ENV)
    if not v:
        return MAX_MEMBER_BYTES, MAX_PACK_BYTES
    try:
        n = int(float(v))
    except (ValueError, OverflowError):
        raise PackError(f"{MAX_BYTES_ENV}={v!r} is not a finite number of bytes") from None
    return n, n


def check_npz_members(path: Path) -> None:
    """Refuse an .npz whose members are not plain ``.npy`` arrays, repeat a name, or would
    unpack to more than the limits (:data:`MAX_MEMBER_BYTES` each, :data:`MAX_PACK_BYTES`
    together; ``DANCEKIT_MAX_PACK_BYTES`` sets both), before reading any of them."""
    import zipfile

    member_limit, total_limit = _byte_limits()
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise PackIntegrityError(f"{path}: unreadable archive ({e}); rebuild the pack") from None
    names = [i.filename for i in infos]
    if len(set(names)) != len(names) or any(not n.endswith(".npy") or "/" in n for n in names):
        raise PackIntegrityError(f"{path}: holds members other than one .npy per array ({', '.join(names[:5])}); "
                                 "rebuild the pack")
    for i in infos:
        if i.file_size > member_limit:
            raise PackError(f"{path}: member {i.filename} would unpack to {i.file_size} bytes, over the limit of "
                            f"{member_limit}; refused before reading (set {MAX_BYTES_ENV} for a larger real pack)")
    total = sum(i.file_size for i in infos)
    if total > total_limit:
        raise PackError(f"{path}: would unpack to {total} bytes, over the limit of {total_limit}; refused "
                        f"(set {MAX_BYTES_ENV} for a larger real pack)")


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
    arrays = {n: _read_npz(d / n) for n in ARRAY_FILES}
    pack = GenrePack(manifest, arrays["library.npz"], arrays["features.npz"], arrays["graph.npz"], path=d)
    if with_model:
        try:
            model_json = json.loads((d / "model.json").read_text())
        except ValueError as e:
            raise PackIntegrityError(f"{d / 'model.json'}: not valid JSON ({e})") from None
        learner_cls = plugins.get("learner", manifest["learner"]["name"])
        pack.model = learner_cls.from_state(model_json, arrays["model.npz"])
    check_arrays(pack, d)
    return pack


_REQUIRED = {
    "library": ("rotations", "root_translation", "take_frame_start", "segment_take", "segment_frames"),
    "features": ("motion_features", "music_range", "motion_range"),
    "graph": ("nodes", "edge_sources", "edge_targets"),
}
#: The graph's costs: the (W, W) matrix of a dense pack, the (E,) kept edges' of a sparse one.
_GRAPH_COSTS = {"dense": "costs", "sparse": "edge_costs"}


def check_arrays(pack: GenrePack, where) -> None:
    """Shapes and index ranges of a pack's arrays, so a re-signed but bad pack fails here."""
    def bad(msg):
        raise PackError(f"{where}: {msg}; rebuild the pack with `dancekit build-pack`")

    kind = pack.manifest["graph"].get("kind", "dense")
    if kind not in _GRAPH_COSTS:
        bad(f"the manifest's graph kind {kind!r} is not one of {', '.join(_GRAPH_COSTS)}")
    for part, keys in _REQUIRED.items():
        arrays = getattr(pack, part)
        for k in keys + ((_GRAPH_COSTS[kind],) if part == "graph" else ()):
            if k not in arrays:
                bad(f"{part} arrays lack {k!r}")
    L, Fe, G = pack.library, pack.features, pack.graph
    S = len(L["segment_frames"])
    T = len(L["take_frame_start"]) - 1
    N = len(L["rotations"])
    J = len(pack.manifest["rig"]["skeleton"]["names"])
    nodes = G["nodes"]
    W = len(nodes)
    if L["rotations"].shape != (N, J, 4) or L["root_translation"].shape != (N, 3):
        bad("library rotations/root translation have the wrong shape")
    for part, k in (("library", "segment_take"), ("library", "take_frame_start"), ("graph", "nodes"),
                    ("graph", "edge_sources"), ("graph", "edge_targets")):
        if getattr(pack, part)[k].dtype.kind not in "iu":
            bad(f"{part} array {k!r} holds {getattr(pack, part)[k].dtype} values, not integer indices")
    for part, k in (("library", "rotations"), ("library", "root_translation"), ("library", "segment_frames"),
                    ("graph", _GRAPH_COSTS[kind])):
        if getattr(pack, part)[k].dtype.kind not in "fiu":
            bad(f"{part} array {k!r} holds {getattr(pack, part)[k].dtype} values, not numbers")
    if not (np.isfinite(L["rotations"]).all() and np.isfinite(L["root_translation"]).all()):
        bad("library rotations or root translation hold NaN or infinite values")
    # |q| in [0.99, 1.01], read as |q|^2 in one float32 pass (no float64 copy of the library)
    sq = np.einsum("...i,...i->...", L["rotations"], L["rotations"]) if N else np.ones(1)
    if N and (sq.min() < 0.99 ** 2 or sq.max() > 1.01 ** 2):
        bad("library rotations are not unit quaternions")
    if len(pack.manifest["takes"]) != T:
        bad(f"the manifest lists {len(pack.manifest['takes'])} takes but the library holds {T}")
    if int(pack.manifest["graph"]["nodes"]) != W:
        bad(f"the manifest's graph has {pack.manifest['graph']['nodes']} nodes but the graph arrays {W}")
    if "foot_contacts" in L and (L["foot_contacts"].shape != (N, 2) or L["foot_contacts"].max(initial=0) > 1):
        bad("library foot contacts are not one 0/1 pair per frame")
    if T < 1 or L["take_frame_start"][0] != 0 or L["take_frame_start"][-1] != N \
            or np.any(np.diff(L["take_frame_start"]) <= 0):
        bad("library take frame offsets are inconsistent")
    if L["segment_take"].shape != (S,) or S == 0 or L["segment_take"].min() < 0 or L["segment_take"].max() >= T:
        bad("library segments point at takes that do not exist")
    SF = L["segment_frames"]
    if SF.shape != (S, 2) or not np.isfinite(SF).all() or np.any(SF[:, 1] <= SF[:, 0]) or SF.min() < 0:
        bad("library segment frames are not increasing finite (start, end) pairs")
    take_len = np.diff(L["take_frame_start"])[L["segment_take"]]
    if np.any(SF[:, 1] > take_len + 1e-3):
        bad("library segments run past the end of their takes")
    C = G[_GRAPH_COSTS[kind]]
    if np.isnan(C).any() or (C < 0).any():
        bad("graph transition costs hold NaN or negative values")
    if Fe["motion_features"].shape[0] != S or Fe["music_range"].shape != (2, 38):
        bad("feature arrays do not match the segments")
    cost_shape = (W, W) if kind == "dense" else G["edge_sources"].shape
    if W == 0 or nodes.min() < 0 or nodes.max() >= S or C.shape != cost_shape:
        bad("graph nodes or costs do not match the segments")
    if kind == "sparse" and (G["edge_targets"].shape != G["edge_sources"].shape or not np.isfinite(C).all()):
        bad("sparse graph edges and their costs do not match")
    for k in ("edge_sources", "edge_targets"):
        e = G[k]
        if e.size and (e.min() < 0 or e.max() >= W):
            bad(f"graph {k} point outside the graph")
    n_in = getattr(pack.model, "n_features_in_", None) if pack.model is not None else None
    if rating_kind(pack.manifest) == "descriptors":
        from .descriptors import DESCRIPTOR_NAMES

        for k in DESCRIPTOR_ARRAYS:
            if k not in Fe or Fe[k].shape != (S,) or (Fe[k].dtype.kind == "f" and not np.isfinite(Fe[k]).all()):
                bad(f"feature array {k!r} is missing or not one finite value per segment")
        R = Fe.get("reference_distances")
        M = Fe.get("reference_music")
        if R is None or M is None or R.ndim != 2 or R.shape[0] != S or M.shape != (R.shape[1], 38) \
                or not np.isfinite(R).all() or not np.isfinite(M).all():
            bad("reference distances or reference music are missing, of the wrong shape or not finite")
        Mw = Fe.get("music_metric")
        if Mw is not None and (Mw.shape != (38,) or not np.isfinite(Mw).all() or (Mw < 0).any()):
            bad("the music metric is not 38 finite non-negative weights")
        used = pack.manifest["rating"].get("descriptors_used") or list(DESCRIPTOR_NAMES)
        if not isinstance(used, list) or not used or any(u not in DESCRIPTOR_NAMES for u in used):
            bad("the rating's descriptors_used are not known descriptors")
        if n_in is not None and n_in != len(used):
            bad(f"the model takes {n_in} descriptors but the rating uses {len(used)}")
        return
    sel = np.asarray(pack.manifest["selected_coefficients"])
    if n_in is not None and n_in != len(sel):
        bad(f"the model takes {n_in} coefficients but the manifest selects {len(sel)}")


DESCRIPTOR_ARRAYS = ("motion_prior_z", "motion_intensity_rank", "segment_duration_s", "segment_bar_phase")


def rating_kind(manifest: dict) -> str:
    """``descriptors`` or ``paper`` (packs from before the descriptor rating are ``paper``)."""
    r = manifest.get("rating")
    return r.get("kind", "paper") if isinstance(r, dict) else "paper"


def synthesis_defaults(manifest: dict) -> dict:
    """The pack's cross-validated ``lambda``, ``successor_cost`` and ``music_weight``."""
    from .solve import DEFAULT_LAMBDA

    r = manifest.get("rating") if isinstance(manifest.get("rating"), dict) else {}
    def num(k, d):
        v = r.get(k, d)
        return float(v) if isinstance(v, (int, float)) and np.isfinite(v) and v >= 0 else d
    return {"lambda": num("lambda", DEFAULT_LAMBDA), "successor_cost": num("successor_cost", 0.0),
            "music_weight": num("music_weight", 0.0), "beat_weight": num("beat_weight", 0.0)}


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
