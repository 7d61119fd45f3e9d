"""dancekit beat markers for Blender (3.4 or later).

Install: Edit > Preferences > Add-ons > Install..., pick this file, enable
"Import-Export: dancekit beat markers". From then on the stock glTF importer
(File > Import > glTF 2.0) turns the beat markers of a dancekit clip
(``animations[i].extras.dancekit``, the same object as ``clip.beats.json``)
into:

* one timeline marker per beat, at the beat's frame in the scene's frame
  rate: ``beat N`` (N counted from 1), ``bar K`` on a downbeat (the first beat
  of bar K);
* one timeline marker per music section, ``section A`` (the section's label);
* the same beats as pose markers of the imported action (shown in the action
  editor with "Show Pose Markers"), so they travel with the action;
* the whole markers object, as JSON, in the action's custom property
  ``dancekit`` (exact times in seconds, the music file and its offset).

A clip imported without the add-on, or its sidecar alone, can be marked with
File > Import > "dancekit beat markers (.beats.json)", or from Python with
``add_markers(scene, markers, action)``.

Times are clip seconds (the animation's own clock, starting at 0); a marker's
frame is ``round(t * fps)`` in the scene's frame rate, as the glTF importer
keys the animation at ``t * fps`` from frame 0. Markers named as this add-on
names them (``beat ...``, ``bar ...``, ``section ...``) are replaced on each
import; other markers are kept. Markers that are not dancekit's (no list of
finite beat times) are refused with a message, and the import goes on.
"""
from __future__ import annotations

import json
import math

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ImportHelper

bl_info = {
    "name": "dancekit beat markers",
    "author": "dancekit",
    "version": (1, 0, 0),
    "blender": (3, 4, 0),
    "location": "File > Import > glTF 2.0 (automatic); File > Import > dancekit beat markers",
    "description": "Beat, bar and section markers from dancekit clips",
    "category": "Import-Export",
}

#: Prefixes of the markers this add-on writes (and replaces on a new import).
PREFIXES = ("beat ", "bar ", "section ")


def scene_fps(scene) -> float:
    """Frames per second of ``scene`` (``render.fps / render.fps_base``)."""
    return scene.render.fps / scene.render.fps_base


def beat_marker_names(markers: dict) -> list[str]:
    """Names of the beat markers, one per beat: ``bar K`` on downbeats, else ``beat N``."""
    beats = markers.get("beat_times") or []
    down = {int(i): k + 1 for k, i in enumerate(sorted(markers.get("downbeat_indices") or []))}
    return [f"bar {down[i]}" if i in down else f"beat {i + 1}" for i in range(len(beats))]


def add_markers(scene, markers: dict, action=None) -> int:
    """Timeline markers (and pose markers on ``action``) for a dancekit markers object.

    Returns the number of beat markers written.
    """
    if not isinstance(markers, dict) or not isinstance(markers.get("beat_times"), list):
        raise ValueError("not dancekit beat markers: no beat_times list")
    if not all(isinstance(t, (int, float)) and math.isfinite(t) for t in markers["beat_times"]):
        raise ValueError("not dancekit beat markers: beat_times must be finite seconds")
    fps = scene_fps(scene)

    def frame(t):
        return int(round(float(t) * fps))

    for m in [m for m in scene.timeline_markers if m.name.startswith(PREFIXES)]:
        scene.timeline_markers.remove(m)
    names = beat_marker_names(markers)
    for name, t in zip(names, markers["beat_times"]):
        scene.timeline_markers.new(name, frame=frame(t))
    for sec in markers.get("sections") or []:
        start = sec.get("start", 0.0) if isinstance(sec, dict) else None
        if isinstance(start, (int, float)) and math.isfinite(start):
            scene.timeline_markers.new(f"section {sec.get('label', '?')}", frame=frame(start))
    if action is not None:
        for m in [m for m in action.pose_markers if m.name.startswith(PREFIXES)]:
            action.pose_markers.remove(m)
        for name, t in zip(names, markers["beat_times"]):
            pm = action.pose_markers.new(name)
            pm.frame = frame(t)
        action["dancekit"] = json.dumps(markers)
    return len(names)


def markers_of_file(path: str) -> dict:
    """The markers object of a ``.beats.json`` sidecar, or of a ``.glb`` / ``.gltf`` clip's first animation."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] == b"glTF":  # GLB: 12-byte header, then the JSON chunk
        length = int.from_bytes(data[12:16], "little")
        doc = json.loads(data[20:20 + length])
    else:
        doc = json.loads(data)
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: not a dancekit clip or beats.json (its JSON is not an object)")
    if "beat_times" in doc:
        return doc
    for anim in doc.get("animations", []):
        m = (anim.get("extras") or {}).get("dancekit")
        if m:
            return m
    raise ValueError(f"{path}: no dancekit beat markers in it")


class glTF2ImportUserExtension:
    """Picked up by Blender's glTF importer for every enabled add-on that defines it."""

    def __init__(self):
        self.markers = None

    def gather_import_animation_after_hook(self, anim_idx, track_name, gltf):
        extras = getattr(gltf.data.animations[anim_idx], "extras", None) or {}
        markers = extras.get("dancekit") if isinstance(extras, dict) else None
        if not markers:
            return
        actions = [action for obj, action in getattr(gltf, "needs_stash", []) if obj.type == "ARMATURE"]
        try:
            add_markers(bpy.context.scene, markers, actions[0] if actions else None)
        except ValueError as e:  # bad markers must not break the import of the clip itself
            print(f"dancekit markers: {e}; the clip is imported without them")
            return
        self.markers = markers

    def gather_import_scene_after_animation_hook(self, gltf_scene, blender_scene, gltf):
        if self.markers is not None:  # the active action may have changed: mark the scene once more
            add_markers(blender_scene, self.markers)


class IMPORT_OT_dancekit_markers(bpy.types.Operator, ImportHelper):
    """Add dancekit beat markers from a .beats.json sidecar (or a .glb clip) to the scene"""

    bl_idname = "import_scene.dancekit_markers"
    bl_label = "dancekit beat markers (.beats.json)"
    filter_glob: StringProperty(default="*.beats.json;*.glb;*.gltf", options={"HIDDEN"})

    def execute(self, context):
        try:
            markers = markers_of_file(self.filepath)
            obj = context.active_object
            action = obj.animation_data.action if obj is not None and obj.animation_data else None
            n = add_markers(context.scene, markers, action)
        except (OSError, ValueError, TypeError, KeyError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"{n} beat markers")
        return {"FINISHED"}


def _menu(self, context):
    self.layout.operator(IMPORT_OT_dancekit_markers.bl_idname, text="dancekit beat markers (.beats.json)")


def register():
    bpy.utils.register_class(IMPORT_OT_dancekit_markers)
    bpy.types.TOPBAR_MT_file_import.append(_menu)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(_menu)
    bpy.utils.unregister_class(IMPORT_OT_dancekit_markers)
