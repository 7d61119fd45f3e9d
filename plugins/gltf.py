"""Exporter ``gltf``: engine-ready glTF 2.0 clips (GLB by default, .gltf + .bin).

Layout of a clip::

    scene
    |- Armature            identity node, not a joint
    |  `- Root             joint 0: ground-plane path and heading (root motion)
    |     `- Hips          height and the rest of the pelvis motion
    |        `- ...        the other joints, rest TRS = skeleton offset, no rotation
    `- Body                proxy capsule mesh, skinned rigidly (optional)

One skin holds every joint, with inverse bind matrices of the rest pose. One
animation per clip, LINEAR, rotation channels on every animated joint and
translation channels on Root and Hips only; its ``extras.dancekit`` holds the
beat markers (:mod:`dancekit.markers`), which are also written to
``<clip>.beats.json`` beside the clip.
"""
from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import numpy as np
import pygltflib as gl

import dancekit
from dancekit import rotations as rot
from dancekit.errors import ArgumentError, RigError
from dancekit.hookspecs import hookimpl
from dancekit.storage import write_atomic
from dancekit.markers import validate_markers
from dancekit.motion import Motion
from dancekit.plugins import Exporter

FORBIDDEN_NAME_CHARS = re.compile(r"[^A-Za-z0-9_\-]")


# -- names ------------------------------------------------------------------
def export_names(names) -> list[str]:
    """ASCII names without ``: . / [ ] ,`` or spaces, unique across the list.

    Every character outside ``[A-Za-z0-9_-]`` becomes ``_``; repeats get
    ``_2``, ``_3``, ... appended.
    """
    out, seen = [], set()
    for name in names:
        base = FORBIDDEN_NAME_CHARS.sub("_", str(name)) or "unnamed"
        candidate, k = base, 2
        while candidate in seen:
            candidate, k = f"{base}_{k}", k + 1
        seen.add(candidate)
        out.append(candidate)
    return out


# -- root motion ----------------------------------------------------------------
def _hips_index(skeleton) -> int:
    try:
        h = skeleton.index("Hips")
    except RigError:
        h = -1
    if h < 0 or skeleton.parents[h] != 0 or skeleton.children(0) != [h]:
        raise RigError("the glTF exporter needs joint 0 'Root' with the single child 'Hips'; "
                       "map the motion onto the canonical rig (dancekit.skeleton.canonical_skeleton)")
    return h


def split_root_motion(motion: Motion, root_motion: bool = True):
    """Channels of Root and Hips for an engine: path + heading on Root, height on Hips.

    Parameters
    ----------
    motion : Motion
    root_motion : bool
        True: Root follows the Hips' ground-plane projection and heading
        (yaw about +Y), Hips carries the height; the world pose of every joint
        equals the motion's forward kinematics. False (in place): Root stays
        at the origin with no rotation and Hips carries height and full
        orientation, i.e. the clip is the motion minus the Hips' horizontal
        path.

    Returns
    -------
    root_translation : (F, 3) metres
    root_rotation : (F, 4) unit quaternions, sign-continuous
    hips_translation : (F, 3) metres, in the Root frame
    hips_rotation : (F, 4) unit quaternions, sign-continuous
    """
    h = _hips_index(motion.skeleton)
    q_root = motion.rotations[:, 0]
    hips_world = motion.root_translation + rot.apply(q_root, motion.skeleton.offsets[h])
    hips_orient = rot.multiply(q_root, motion.rotations[:, h])
    F = motion.n_frames
    ground = hips_world * np.array([1.0, 0.0, 1.0])
    if root_motion:
        root_t = ground
        root_q = rot.about_y(rot.yaw_of(hips_orient))
    else:
        root_t = np.zeros((F, 3))
        root_q = np.tile(rot.IDENTITY, (F, 1))
    inv = rot.conjugate(root_q)
    hips_t = rot.apply(inv, hips_world - ground)  # (0, height, 0) in both variants
    hips_q = rot.multiply(inv, hips_orient)
    return (root_t, rot.make_continuous(rot.normalize(root_q)),
            hips_t, rot.make_continuous(rot.normalize(hips_q)))


# -- proxy body ---------------------------------------------------------------
def capsule(length: float, radius: float, sections: int = 10):
    """A closed capsule along +Z centred at the origin: a cylinder of ``length``
    (between the centres of its end caps) and ``radius`` with hemispherical caps.

    ``sections`` (even, >= 4) points around each ring and rings from pole to pole.
    Written here (numpy) rather than taken from trimesh, whose import costs 0.4 s
    in every fresh synth process.

    Returns
    -------
    vertices : (V, 3) float64 metres, V = sections^2 + 2
    normals : (V, 3) float64 unit outward normals
    faces : (2 sections^2, 3) int, counter-clockwise seen from outside
    """
    n = int(sections)
    if n < 4 or n % 2:
        raise ArgumentError(f"a capsule needs an even number of sections >= 4, got {sections}")
    polar = np.linspace(0.0, np.pi, n + 1)[1:-1]              # ring angles from the -Z pole
    polar = np.insert(polar, n // 2, polar[n // 2 - 1])         # the equator twice: the cylinder's ends
    upper = np.arange(len(polar)) >= n // 2
    around = 2.0 * np.pi * np.arange(n) / n
    ring_n = np.stack([np.sin(polar)[:, None] * np.cos(around)[None, :],
                       np.sin(polar)[:, None] * np.sin(around)[None, :],
                       -np.cos(polar)[:, None] * np.ones(n)[None, :]], axis=-1)   # (rings, n, 3)
    centre_z = np.where(upper, 0.5 * length, -0.5 * length)
    ring_v = radius * ring_n + np.stack([np.zeros_like(centre_z), np.zeros_like(centre_z), centre_z],
                                        axis=-1)[:, None, :]
    poles_v = np.array([[0.0, 0.0, -0.5 * length - radius], [0.0, 0.0, 0.5 * length + radius]])
    vertices = np.concatenate([poles_v[:1], ring_v.reshape(-1, 3), poles_v[1:]])
    normals = np.concatenate([[[0.0, 0.0, -1.0]], ring_n.reshape(-1, 3), [[0.0, 0.0, 1.0]]])
    rings, top = len(polar), len(vertices) - 1
    idx = 1 + np.arange(rings * n).reshape(rings, n)
    nxt = np.roll(idx, -1, axis=1)
    faces = [np.stack([np.zeros(n, int), nxt[0], idx[0]], axis=1)]                # bottom fan
    for r in range(rings - 1):
        a, b, c, d = idx[r], nxt[r], idx[r + 1], nxt[r + 1]
        faces += [np.stack([a, b, d], axis=1), np.stack([a, d, c], axis=1)]
    faces.append(np.stack([np.full(n, top), idx[-1], nxt[-1]], axis=1))            # top fan
    return vertices, normals, np.concatenate(faces)


def proxy_body(skeleton, sections: int = 10):
    """A capsule per bone in the rest pose, each skinned rigidly to one joint.

    A bone runs from a joint to each child (bones hanging from ``Root`` are
    skipped: Root is a floor point, not a limb); it is skinned to the parent
    joint. A leaf joint gets a short capsule continuing its parent's bone,
    skinned to the leaf itself (head, hands, toes).

    Returns
    -------
    positions : (V, 3) float32 metres, rest pose, world frame
    normals : (V, 3) float32 unit vectors
    indices : (T, 3) uint16 or uint32
    joints : (V, 4) uint8, [joint, 0, 0, 0]
    weights : (V, 4) float32, [1, 0, 0, 0]
    """
    rest = skeleton.rest_positions()
    parents = skeleton.parents
    pieces = []  # (start, end, joint)
    for j in range(1, skeleton.n_joints):
        p = parents[j]
        if p > 0:
            pieces.append((rest[p], rest[j], p))
        if not skeleton.children(j) and p >= 0:
            d = skeleton.offsets[j]
            n = np.linalg.norm(d)
            if n > 1e-6:
                pieces.append((rest[j], rest[j] + d / n * max(0.5 * n, 0.1), j))
    verts, norms, faces, joint_of = [], [], [], []
    base = 0
    for a, b, joint in pieces:
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-4:
            continue
        radius = min(float(np.clip(0.2 * length, 0.02, 0.06)), 0.3 * length)
        v, nrm, f = capsule(length - 2 * radius, radius, sections)
        turn = rot.to_matrix(rot.from_two_vectors(np.array([0.0, 0.0, 1.0]), d))
        verts.append(v @ turn.T + 0.5 * (a + b))
        norms.append(nrm @ turn.T)
        faces.append(f + base)
        joint_of.append(np.full(len(v), joint))
        base += len(v)
    positions = np.concatenate(verts).astype(np.float32)
    n = np.concatenate(norms)
    normals = (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)
    index_type = np.uint16 if base < 65535 else np.uint32
    indices = np.concatenate(faces).astype(index_type)
    joints = np.zeros((base, 4), np.uint8)
    joints[:, 0] = np.concatenate(joint_of)
    weights = np.zeros((base, 4), np.float32)
    weights[:, 0] = 1.0
    return positions, normals, indices, joints, weights


# -- document ----------------------------------------------------------------
class _Blob:
    """Collects binary data, bufferViews and accessors of one glTF buffer."""

    COMPONENT = {np.dtype(np.float32): gl.FLOAT, np.dtype(np.uint8): gl.UNSIGNED_BYTE,
                 np.dtype(np.uint16): gl.UNSIGNED_SHORT, np.dtype(np.uint32): gl.UNSIGNED_INT}
    TYPE = {1: gl.SCALAR, 3: gl.VEC3, 4: gl.VEC4, 16: gl.MAT4}

    def __init__(self, doc: gl.GLTF2):
        self.doc = doc
        self.data = bytearray()

    def add(self, array: np.ndarray, target: int | None = None, minmax: bool = False) -> int:
        a = np.ascontiguousarray(array)
        width = 1 if a.ndim == 1 else a.shape[1]
        self.data.extend(b"\0" * (-len(self.data) % 4))
        view = gl.BufferView(buffer=0, byteOffset=len(self.data), byteLength=a.nbytes, target=target)
        self.data.extend(a.tobytes())
        self.doc.bufferViews.append(view)
        acc = gl.Accessor(bufferView=len(self.doc.bufferViews) - 1, componentType=self.COMPONENT[a.dtype],
                          count=len(a), type=self.TYPE[width])
        if minmax:  # from the very float32 values written
            flat = a.reshape(len(a), width)
            acc.min = [float(v) for v in flat.min(axis=0)]
            acc.max = [float(v) for v in flat.max(axis=0)]
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1


def gltf_document(motion: Motion, markers: dict | None = None, mesh: bool = True,
                  root_motion: bool = True, clip_name: str = "clip",
                  markers_checked: bool = False) -> tuple[gl.GLTF2, bytes]:
    """The glTF document of a clip and its binary buffer.

    Parameters
    ----------
    motion : Motion
        On a rig whose joint 0 is ``Root`` with the single child ``Hips``.
    markers : dict or None
        Beat markers (:func:`dancekit.markers.build_markers`), stored as
        ``animations[0].extras.dancekit``.
    mesh : bool
        Include the skinned proxy body.
    root_motion : bool
        See :func:`split_root_motion`.
    clip_name : str
        Animation name (sanitised).
    markers_checked : bool
        ``markers`` passed :func:`~dancekit.markers.validate_markers` already (the
        exporter checks them before any work); otherwise they are checked here. The
        check is a quarter of a second on a 462 s song, so it runs once.

    Returns
    -------
    doc : pygltflib.GLTF2
        With one buffer of ``byteLength == len(blob)`` and no uri.
    blob : bytes
    """
    sk = motion.skeleton
    J, F = sk.n_joints, motion.n_frames
    h = _hips_index(sk)
    if mesh and J > 255:
        raise RigError(f"the proxy body's unsigned-byte joint indices allow 255 joints, the rig has {J}; use mesh=False")
    names = export_names(["Armature", *sk.names, "Body", "BodyMesh", "BodyMaterial", "Skin", clip_name])
    armature_name, joint_names = names[0], names[1:J + 1]
    body_name, mesh_name, material_name, skin_name, anim_name = names[J + 1:]

    doc = gl.GLTF2(asset=gl.Asset(version="2.0", generator=f"dancekit {getattr(dancekit, '__version__', '')}".strip()))
    blob = _Blob(doc)
    node_of = np.arange(J) + 1  # node index of each joint; node 0 is Armature
    doc.nodes.append(gl.Node(name=armature_name, children=[1]))
    for j in range(J):
        kids = [int(node_of[c]) for c in sk.children(j)]
        doc.nodes.append(gl.Node(name=joint_names[j], translation=[float(v) for v in sk.offsets[j]],
                                 children=kids or None))
    rest = sk.rest_positions()
    ibm = np.tile(np.eye(4), (J, 1, 1))
    ibm[:, :3, 3] = -rest
    ibm_acc = blob.add(ibm.transpose(0, 2, 1).reshape(J, 16).astype(np.float32))  # column-major
    doc.skins.append(gl.Skin(name=skin_name, joints=[int(n) for n in node_of],
                             inverseBindMatrices=ibm_acc, skeleton=int(node_of[0])))
    scene_nodes = [0]
    if mesh:
        pos, nrm, idx, jnt, wgt = proxy_body(sk)
        attrs = gl.Attributes(POSITION=blob.add(pos, gl.ARRAY_BUFFER, minmax=True),
                              NORMAL=blob.add(nrm, gl.ARRAY_BUFFER),
                              JOINTS_0=blob.add(jnt, gl.ARRAY_BUFFER),
                              WEIGHTS_0=blob.add(wgt, gl.ARRAY_BUFFER))
        indices = blob.add(idx.reshape(-1), gl.ELEMENT_ARRAY_BUFFER)
        doc.materials.append(gl.Material(name=material_name, pbrMetallicRoughness=gl.PbrMetallicRoughness(
            baseColorFactor=[0.72, 0.74, 0.78, 1.0], metallicFactor=0.0, roughnessFactor=0.8)))
        doc.meshes.append(gl.Mesh(name=mesh_name, primitives=[
            gl.Primitive(attributes=attrs, indices=indices, material=0, mode=gl.TRIANGLES)]))
        doc.nodes.append(gl.Node(name=body_name, mesh=0, skin=0))
        scene_nodes.append(len(doc.nodes) - 1)
    doc.scenes.append(gl.Scene(name="Scene", nodes=scene_nodes))
    doc.scene = 0

    # animation
    root_t, root_q, hips_t, hips_q = split_root_motion(motion, root_motion)
    local_q = motion.rotations.copy()
    local_q[:, 0], local_q[:, h] = root_q, hips_q
    local_q = rot.make_continuous(rot.normalize(local_q), axis=0)
    times = blob.add((np.arange(F) / motion.fps).astype(np.float32), minmax=True)
    samplers, channels = [], []

    def channel(joint: int, path: str, values: np.ndarray):
        out = blob.add(values.astype(np.float32), minmax=True)
        samplers.append(gl.AnimationSampler(input=times, output=out, interpolation="LINEAR"))
        channels.append(gl.AnimationChannel(sampler=len(samplers) - 1,
                                            target=gl.AnimationChannelTarget(node=int(node_of[joint]), path=path)))

    if root_motion:
        channel(0, gl.TRANSLATION, root_t)
        channel(0, gl.ROTATION, local_q[:, 0])
    channel(h, gl.TRANSLATION, hips_t)
    for j in range(1, J):
        channel(j, gl.ROTATION, local_q[:, j])
    anim = gl.Animation(name=anim_name, samplers=samplers, channels=channels)
    if markers is not None:
        anim.extras = {"dancekit": markers if markers_checked else validate_markers(markers)}
    doc.animations.append(anim)
    data = bytes(blob.data) + b"\0" * (-len(blob.data) % 4)
    doc.buffers.append(gl.Buffer(byteLength=len(data)))
    return doc, data


def document_json(doc: gl.GLTF2, **dump_kw) -> str:
    """The glTF JSON of ``doc``, with each animation's ``extras`` exactly as given.

    pygltflib drops empty lists and dicts everywhere, extras included, so a clip
    with no downbeats or no segments would lose those (required) marker keys.
    """
    data = json.loads(doc.gltf_to_json(separators=(",", ":"), indent=None))
    for anim, out in zip(doc.animations, data.get("animations", [])):
        if anim.extras:
            out["extras"] = anim.extras
    return json.dumps(data, **dump_kw)


def glb_bytes(doc: gl.GLTF2, blob: bytes) -> bytes:
    """GLB container: 12-byte header, JSON chunk (space padded), BIN chunk (zero padded)."""
    js = document_json(doc, separators=(",", ":")).encode("utf-8")
    js += b" " * (-len(js) % 4)
    blob += b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    return b"".join([struct.pack("<4sII", b"glTF", 2, total),
                     struct.pack("<I4s", len(js), b"JSON"), js,
                     struct.pack("<I4s", len(blob), b"BIN\0"), blob])


def sidecar_path(path: Path) -> Path:
    """``<clip>.beats.json`` beside the clip file."""
    path = Path(path)
    return path.with_name(path.stem + ".beats.json")


class GltfExporter(Exporter):
    name = "gltf"
    extensions = (".glb", ".gltf")
    options = ("mesh", "root_motion")
    option_types = {"mesh": bool, "root_motion": bool}
    description = "glTF 2.0 clip (skin, proxy body, beat markers in extras); .glb or .gltf + .bin by suffix"

    def write(self, motion: Motion, path, markers: dict | None = None, mesh: bool = True,
              root_motion: bool = True, fps: float | None = None, **options) -> Path:
        """Write ``motion`` to ``path`` (.glb, or .gltf with a .bin beside it).

        Parameters
        ----------
        motion : Motion
        path : path
            Suffix ``.glb`` (binary, one file) or ``.gltf`` (JSON + ``<stem>.bin``).
        markers : dict or None
            Beat markers; also written to ``<stem>.beats.json``.
        mesh : bool
            Include the skinned proxy body.
        root_motion : bool
            Root carries the ground path and heading (True) or stays at the
            origin (False, in place).
        fps : float or None
            Resample to this frame rate first.

        Returns
        -------
        Path of the clip.
        """
        if options:
            raise ArgumentError(f"gltf exporter got unknown options {sorted(options)}; "
                                "it takes markers, mesh, root_motion and fps")
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in self.extensions:
            raise ArgumentError(f"{path}: the gltf exporter writes .glb or .gltf files; change the suffix")
        if not path.parent.is_dir():
            raise ArgumentError(f"{path.parent}: output folder does not exist; create it first")
        if fps is not None and float(fps) != motion.fps:
            motion = motion.resampled(float(fps))
        if markers is not None:
            validate_markers(markers)
        doc, blob = gltf_document(motion, markers, mesh=mesh, root_motion=root_motion, clip_name=path.stem,
                                  markers_checked=True)
        if suffix == ".glb":
            write_atomic(path, glb_bytes(doc, blob))
        else:
            bin_path = path.with_suffix(".bin")
            doc.buffers[0].uri = bin_path.name
            write_atomic(bin_path, blob)
            write_atomic(path, document_json(doc, indent=1).encode("utf-8"))
        if markers is not None:
            write_atomic(sidecar_path(path), (json.dumps(markers, indent=1) + "\n").encode("utf-8"))
        return path


@hookimpl
def dancekit_exporters():
    return [GltfExporter()]
