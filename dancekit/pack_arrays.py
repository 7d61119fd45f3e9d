"""The pack's arrays: their layout, how they are written, read and checked, in one place.

A pack holds three array files besides the learner's state (``model.npz``, whose
layout belongs to the learner plugin):

- ``library.npz`` (:class:`LibraryArrays`): the captured takes' motion and the segment table;
- ``features.npz`` (:class:`FeatureArrays`): per-segment features and the rating's descriptors;
- ``graph.npz`` (:class:`GraphArrays`): the motion graph, dense (every pair's cost) or sparse.

Each class names its arrays (shapes and units in its docstring), casts them to
their stored dtypes (:meth:`to_arrays`), and is rebuilt from a file's arrays
with its members checked by name (:meth:`from_arrays`: a missing member or one
the format does not know is refused). :func:`check_pack_arrays` then checks
shapes, dtypes, finiteness and cross-references against the manifest, so a
re-signed but bad pack fails on load. The files are plain ``.npy`` members of
a zip (:func:`write_npz`, :func:`read_npz`), read with ``allow_pickle=False``
after their unpacked sizes are bounded (:func:`check_npz_members`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .errors import PackError, PackIntegrityError

LIBRARY_FILE = "library.npz"
FEATURES_FILE = "features.npz"
GRAPH_FILE = "graph.npz"
MODEL_FILE = "model.npz"
ARRAY_FILES = (LIBRARY_FILE, FEATURES_FILE, GRAPH_FILE, MODEL_FILE)

#: Bounds on what a pack's .npz members may unpack to (checked before any is read).
MAX_MEMBER_BYTES = 2 << 30
MAX_PACK_BYTES = 4 << 30
MAX_BYTES_ENV = "DANCEKIT_MAX_PACK_BYTES"
#: Music features per segment (:data:`dancekit.feature.music.MUSIC_FEATURE_NAMES`).
N_MUSIC_FEATURES = 38


class _Arrays:
    """Named arrays of one pack file: ``DTYPES`` maps each member to its stored dtype;
    members in ``OPTIONAL`` may be absent (None)."""

    FILE = ""
    DTYPES: dict = {}
    OPTIONAL: frozenset = frozenset()

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The members to store, each cast to its dtype (absent optional ones left out)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = np.asarray(v).astype(self.DTYPES[f.name], copy=False)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict, where) -> "_Arrays":
        """Rebuild from a file's arrays; a missing member or one the format does not know is refused."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(arrays) - names)
        if unknown:
            raise PackError(f"{where}: {cls.FILE} holds arrays the pack format does not know "
                                     f"({', '.join(unknown)}); rebuild the pack with `dancekit build-pack`")
        missing = sorted(names - set(arrays) - cls.OPTIONAL)
        if missing:
            raise PackError(f"{where}: {cls.FILE} lacks {', '.join(map(repr, missing))}; rebuild the pack "
                            "with `dancekit build-pack`")
        return cls(**{n: arrays.get(n) for n in names})


@dataclass(frozen=True)
class LibraryArrays(_Arrays):
    """``library.npz``: the captured motion of every take and the segment table.

    Attributes
    ----------
    rotations : (N, J, 4) float32 unit quaternions (x, y, z, w), local joint rotations per frame
        of all takes, one after the other, sign-continuous within a take
    root_translation : (N, 3) float32 metres, the root's position per frame (floor levelled, y up)
    take_frame_start : (T + 1,) int64, first frame of each take in the rows above, then N
    take_offsets : (T, J, 3) float32 metres, each take's own bone offsets
    segment_take : (S,) int64, the take of each segment
    segment_frames : (S, 2) float64, (start, end) frame of each segment within its take
    segment_genre : (S,) int64, index into the manifest's ``genres``
    segment_has_music : (S,) bool, the segment was danced to music (else motion-only capture)
    foot_contacts : (N, 2) uint8, 1 where the left / right foot is planted (packs before
        foot contacts: absent)
    """

    FILE = LIBRARY_FILE
    DTYPES = {"rotations": np.float32, "root_translation": np.float32, "take_frame_start": np.int64,
              "take_offsets": np.float32, "segment_take": np.int64, "segment_frames": np.float64,
              "segment_genre": np.int64, "segment_has_music": np.bool_, "foot_contacts": np.uint8}
    OPTIONAL = frozenset({"foot_contacts"})

    rotations: np.ndarray
    root_translation: np.ndarray
    take_frame_start: np.ndarray
    take_offsets: np.ndarray
    segment_take: np.ndarray
    segment_frames: np.ndarray
    segment_genre: np.ndarray
    segment_has_music: np.ndarray
    foot_contacts: np.ndarray | None = None

    @classmethod
    def from_takes(cls, takes: list, take_genre: list[int], contacts: list[np.ndarray]) -> "LibraryArrays":
        """The library of analysed takes (:class:`dancekit.corpus.TakeAnalysis`, in pack order).

        Parameters
        ----------
        takes : the takes, each with ``motion`` and ``segment_frames (S_t, 2)``
        take_genre : per take, its index into the manifest's ``genres``
        contacts : per take, foot contacts ``(F_t, 2)`` bool (:func:`dancekit.feet.foot_contacts`)
        """
        from . import rotations as rot

        def per_segment(values):
            return np.concatenate([np.full(len(a.segment_frames), v) for a, v in zip(takes, values)])

        arrays = dict(
            rotations=np.concatenate([rot.make_continuous(a.motion.rotations) for a in takes]),
            root_translation=np.concatenate([a.motion.root_translation for a in takes]),
            take_frame_start=np.cumsum([0] + [a.motion.n_frames for a in takes]),
            take_offsets=np.stack([a.motion.skeleton.offsets for a in takes]),
            segment_take=per_segment(range(len(takes))),
            segment_frames=np.concatenate([a.segment_frames for a in takes]),
            segment_genre=per_segment(take_genre),
            segment_has_music=per_segment([a.has_music for a in takes]),
            foot_contacts=np.concatenate(contacts))
        return cls(**{k: np.asarray(v).astype(cls.DTYPES[k], copy=False) for k, v in arrays.items()})


@dataclass(frozen=True)
class FeatureArrays(_Arrays):
    """``features.npz``: per-segment features and, for the descriptor rating, its descriptors.

    Attributes
    ----------
    motion_features : (S, 6, M) float32, normalised motion features of each segment's 6 windows (paper 3.2)
    music_range, motion_range : (2, 38) / (2, M) float32, the min-max normalisers (row 0 min, row 1 max)
    motion_prior_z : (S,) float32, standardised motion prior (mean ``Dist_m`` to the references)
    motion_intensity_rank : (S,) float32 in [0, 1], rank of the segment's mean joint speed
    segment_duration_s : (S,) float32 seconds
    segment_bar_phase : (S,) int64, beat of the bar the segment starts on (0 = downbeat)
    segment_beat_alignment : (S,) float32 in [0, 1], kinetic minima on the segment's beats
    reference_distances : (S, R) float16 metres, ``Dist_m`` of each segment to the R references
    reference_music : (R, 38 (1 + c)) float32, the references' music vectors with ``c`` segments of
        context (the manifest's ``rating.music_context``, :func:`dancekit.descriptors.music_context`)
    music_metric : (38 (1 + c),) float32 >= 0, the learned weights of the music distance

    The descriptor arrays are absent in ``paper`` packs (the paper's correlation rating).
    """

    FILE = FEATURES_FILE
    DTYPES = {"motion_features": np.float32, "music_range": np.float32, "motion_range": np.float32,
              "motion_prior_z": np.float32, "motion_intensity_rank": np.float32,
              "segment_duration_s": np.float32, "segment_bar_phase": np.int64,
              "segment_beat_alignment": np.float32, "reference_distances": np.float16,
              "reference_music": np.float32, "music_metric": np.float32}
    #: per-segment descriptors every descriptor-rating pack holds
    DESCRIPTORS = ("motion_prior_z", "motion_intensity_rank", "segment_duration_s", "segment_bar_phase")
    OPTIONAL = frozenset(DTYPES) - {"motion_features", "music_range", "motion_range"}

    motion_features: np.ndarray
    music_range: np.ndarray
    motion_range: np.ndarray
    motion_prior_z: np.ndarray | None = None
    motion_intensity_rank: np.ndarray | None = None
    segment_duration_s: np.ndarray | None = None
    segment_bar_phase: np.ndarray | None = None
    segment_beat_alignment: np.ndarray | None = None
    reference_distances: np.ndarray | None = None
    reference_music: np.ndarray | None = None
    music_metric: np.ndarray | None = None


@dataclass(frozen=True)
class GraphArrays(_Arrays):
    """``graph.npz``: the motion graph over the kept segments (paper 4).

    Attributes
    ----------
    nodes : (W,) int64, the library segment of each graph node
    edge_sources, edge_targets : (E,) int64, the kept transitions (node indices)
    costs : (W, W) float32 transition costs between every pair (dense packs; natural successors 0)
    edge_costs : (E,) float32 costs of the kept transitions (sparse packs: a kNN graph)
    """

    FILE = GRAPH_FILE
    DTYPES = {"nodes": np.int64, "edge_sources": np.int64, "edge_targets": np.int64,
              "costs": np.float32, "edge_costs": np.float32}
    OPTIONAL = frozenset({"costs", "edge_costs"})
    KINDS = ("dense", "sparse")

    nodes: np.ndarray
    edge_sources: np.ndarray
    edge_targets: np.ndarray
    costs: np.ndarray | None = None
    edge_costs: np.ndarray | None = None

    @property
    def kind(self) -> str:
        """``dense`` (``costs`` between every pair) or ``sparse`` (``edge_costs`` of kept edges)."""
        return "dense" if self.costs is not None else "sparse"

    @property
    def n_nodes(self) -> int:
        return int(len(self.nodes))

    @classmethod
    def from_graph(cls, motion_graph, sparse: bool) -> "GraphArrays":
        """The arrays of a :class:`dancekit.graph.MotionGraph` (or its sparse kin)."""
        return cls(nodes=motion_graph.nodes, edge_sources=motion_graph.edge_sources,
                   edge_targets=motion_graph.edge_targets,
                   costs=None if sparse else motion_graph.costs,
                   edge_costs=motion_graph.edge_costs if sparse else None)


# -- files ---------------------------------------------------------------------------


def write_npz(path: Path, arrays: dict[str, np.ndarray]):
    """A compressed .npz with fixed zip timestamps, so equal arrays give equal bytes."""
    import io
    import zipfile

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key in sorted(arrays):
            a = np.asanyarray(arrays[key])
            if a.dtype == object:
                raise ValueError(f"array {Path(path).name}:{key} has dtype object; packs hold no pickles")
            buf = io.BytesIO()
            np.lib.format.write_array(buf, a, allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


def read_npz(path: Path) -> dict:
    """The arrays of one pack file, refused if it is a pickle, not a zip of ``.npy``
    members, over the size limits, or holds object arrays."""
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


def write_pack_arrays(folder: Path, library: LibraryArrays, features: FeatureArrays, graph: GraphArrays,
                      model_arrays: dict[str, np.ndarray]) -> None:
    """Write the four array files of a pack into ``folder``."""
    for arrays in (library, features, graph):
        write_npz(Path(folder) / arrays.FILE, arrays.to_arrays())
    write_npz(Path(folder) / MODEL_FILE, model_arrays)


def read_pack_arrays(folder: Path) -> tuple[LibraryArrays, FeatureArrays, GraphArrays, dict]:
    """The arrays of the pack in ``folder`` (files already verified against the manifest),
    members checked by name; the learner's arrays as a dict."""
    d = Path(folder)
    parts = tuple(cls.from_arrays(read_npz(d / cls.FILE), d) for cls in (LibraryArrays, FeatureArrays, GraphArrays))
    return parts + (read_npz(d / MODEL_FILE),)


# -- checks --------------------------------------------------------------------------


def check_pack_arrays(manifest: dict, library: LibraryArrays, features: FeatureArrays, graph: GraphArrays,
                      model, rating: str, where) -> None:
    """Shapes, dtypes, finiteness and index ranges of a pack's arrays against its manifest,
    so a re-signed but bad pack fails here (a one-line :class:`PackError`). ``rating`` is the
    pack's rating kind (``descriptors`` or ``paper``: :func:`dancekit.pack.rating_kind`)."""
    def bad(msg):
        raise PackError(f"{where}: {msg}; rebuild the pack with `dancekit build-pack`")

    kind = manifest["graph"].get("kind", "dense")
    if kind not in GraphArrays.KINDS:
        bad(f"the manifest's graph kind {kind!r} is not one of {', '.join(GraphArrays.KINDS)}")
    cost_name, other = ("costs", "edge_costs") if kind == "dense" else ("edge_costs", "costs")
    C = getattr(graph, cost_name)
    if C is None:
        bad(f"graph arrays lack {cost_name!r}")
    if getattr(graph, other) is not None:
        bad(f"a {kind} graph holds {other!r} as well; one pack has one kind of transition costs")
    L, Fe, G = library, features, graph
    S = len(L.segment_frames)
    T = len(L.take_frame_start) - 1
    N = len(L.rotations)
    J = len(manifest["rig"]["skeleton"]["names"])
    W = len(G.nodes)
    if L.rotations.shape != (N, J, 4) or L.root_translation.shape != (N, 3):
        bad("library rotations/root translation have the wrong shape")
    for part, k in (("library", "segment_take"), ("library", "take_frame_start"), ("graph", "nodes"),
                    ("graph", "edge_sources"), ("graph", "edge_targets")):
        a = getattr(L if part == "library" else G, k)
        if a.dtype.kind not in "iu":
            bad(f"{part} array {k!r} holds {a.dtype} values, not integer indices")
    for part, k in (("library", "rotations"), ("library", "root_translation"), ("library", "segment_frames"),
                    ("graph", cost_name)):
        a = getattr(L if part == "library" else G, k)
        if a.dtype.kind not in "fiu":
            bad(f"{part} array {k!r} holds {a.dtype} values, not numbers")
    if not (np.isfinite(L.rotations).all() and np.isfinite(L.root_translation).all()):
        bad("library rotations or root translation hold NaN or infinite values")
    # |q| in [0.99, 1.01], read as |q|^2 in one float32 pass (no float64 copy of the library)
    sq = np.einsum("...i,...i->...", L.rotations, L.rotations) if N else np.ones(1)
    if N and (sq.min() < 0.99 ** 2 or sq.max() > 1.01 ** 2):
        bad("library rotations are not unit quaternions")
    if len(manifest["takes"]) != T:
        bad(f"the manifest lists {len(manifest['takes'])} takes but the library holds {T}")
    if int(manifest["graph"]["nodes"]) != W:
        bad(f"the manifest's graph has {manifest['graph']['nodes']} nodes but the graph arrays {W}")
    if L.foot_contacts is not None and (L.foot_contacts.shape != (N, 2) or L.foot_contacts.max(initial=0) > 1):
        bad("library foot contacts are not one 0/1 pair per frame")
    if T < 1 or L.take_frame_start[0] != 0 or L.take_frame_start[-1] != N or np.any(np.diff(L.take_frame_start) <= 0):
        bad("library take frame offsets are inconsistent")
    if L.take_offsets.shape != (T, J, 3):
        bad("library take offsets are not one (joints, 3) table per take")
    for k in ("segment_genre", "segment_has_music"):
        if getattr(L, k).shape != (S,):
            bad(f"library array {k!r} is not one value per segment")
    if L.segment_take.shape != (S,) or S == 0 or L.segment_take.min() < 0 or L.segment_take.max() >= T:
        bad("library segments point at takes that do not exist")
    SF = L.segment_frames
    if SF.shape != (S, 2) or not np.isfinite(SF).all() or np.any(SF[:, 1] <= SF[:, 0]) or SF.min() < 0:
        bad("library segment frames are not increasing finite (start, end) pairs")
    take_len = np.diff(L.take_frame_start)[L.segment_take]
    if np.any(SF[:, 1] > take_len + 1e-3):
        bad("library segments run past the end of their takes")
    if np.isnan(C).any() or (C < 0).any():
        bad("graph transition costs hold NaN or negative values")
    if Fe.motion_features.shape[0] != S or Fe.music_range.shape != (2, N_MUSIC_FEATURES):
        bad("feature arrays do not match the segments")
    cost_shape = (W, W) if kind == "dense" else G.edge_sources.shape
    if W == 0 or G.nodes.min() < 0 or G.nodes.max() >= S or C.shape != cost_shape:
        bad("graph nodes or costs do not match the segments")
    if kind == "sparse" and (G.edge_targets.shape != G.edge_sources.shape or not np.isfinite(C).all()):
        bad("sparse graph edges and their costs do not match")
    for k in ("edge_sources", "edge_targets"):
        e = getattr(G, k)
        if e.size and (e.min() < 0 or e.max() >= W):
            bad(f"graph {k} point outside the graph")
    n_in = getattr(model, "n_features_in_", None) if model is not None else None
    if rating == "descriptors":
        from .descriptors import DESCRIPTOR_NAMES

        for k in FeatureArrays.DESCRIPTORS + ("segment_beat_alignment",):
            a = getattr(Fe, k)
            if a is None and k == "segment_beat_alignment":  # packs from before the beat term
                continue
            if a is None or a.shape != (S,) or (a.dtype.kind == "f" and not np.isfinite(a).all()):
                bad(f"feature array {k!r} is missing or not one finite value per segment")
        R, M = Fe.reference_distances, Fe.reference_music
        width = N_MUSIC_FEATURES * (1 + int(manifest["rating"].get("music_context", 0)))
        if R is None or M is None or R.ndim != 2 or R.shape[0] != S or M.shape != (R.shape[1], width) \
                or not np.isfinite(R).all() or not np.isfinite(M).all():
            bad("reference distances or reference music are missing, of the wrong shape or not finite")
        Mw = Fe.music_metric
        if Mw is not None and (Mw.shape != (width,) or not np.isfinite(Mw).all() or (Mw < 0).any()):
            bad(f"the music metric is not {width} finite non-negative weights")
        used = manifest["rating"].get("descriptors_used") or list(DESCRIPTOR_NAMES)
        if not isinstance(used, list) or not used or any(u not in DESCRIPTOR_NAMES for u in used):
            bad("the rating's descriptors_used are not known descriptors")
        if n_in is not None and n_in != len(used):
            bad(f"the model takes {n_in} descriptors but the rating uses {len(used)}")
        return
    sel = np.asarray(manifest["selected_coefficients"])
    if n_in is not None and n_in != len(sel):
        bad(f"the model takes {n_in} coefficients but the manifest selects {len(sel)}")
