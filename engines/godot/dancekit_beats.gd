@tool
class_name DancekitBeats
extends GLTFDocumentExtension
## Godot 4 glTF import extension: turns dancekit beat markers into method-track keys.
##
## NOT RUN HERE: this script was written against the Godot 4 API documentation
## and has not been executed or imported in Godot by the dancekit tests.
##
## A dancekit clip stores its beat markers in animations[i].extras.dancekit
## (and beside the clip in <clip>.beats.json; see schemas/beat-markers.schema.json).
## Godot ignores animation extras, so this extension reads them from the raw
## glTF JSON after import and adds, to each matching animation, a method track
## on the scene root with one key per beat:
##
##     _on_dancekit_beat(beat_index: int, is_downbeat: bool, strength: float)
##
## Give the imported scene's root a script with that method (or inherit the
## scene) to react to beats. Beat keys are placed at the exact beat seconds, so
## Godot's re-baking of the pose tracks at the import option animation/fps does
## not move them; set animation/fps to the clip's fps (markers "fps") to keep the
## pose keys exact as well.
##
## Install: copy this folder to res://addons/dancekit_beats/ and enable the
## plugin (plugin.cfg / plugin.gd register the extension), or register it from
## your own EditorPlugin:
##     GLTFDocument.register_gltf_document_extension(DancekitBeats.new())

const METHOD := &"_on_dancekit_beat"
const TRACK_META := &"dancekit"


func _import_post(state: GLTFState, root: Node) -> Error:
	var doc_animations: Array = state.json.get("animations", [])
	if doc_animations.is_empty():
		return OK
	var players := root.find_children("*", "AnimationPlayer", true, false)
	if players.is_empty():
		return OK
	var player := players[0] as AnimationPlayer
	for gltf_animation in doc_animations:
		var extras: Dictionary = gltf_animation.get("extras", {})
		if not extras.has("dancekit"):
			continue
		add_beat_tracks(player, String(gltf_animation.get("name", "")), extras["dancekit"])
	return OK


## Add a method track with one key per beat to animation `anim_name` of `player`.
## `markers` is the dancekit beat-markers dictionary. Returns false when the
## animation is absent.
static func add_beat_tracks(player: AnimationPlayer, anim_name: String, markers: Dictionary) -> bool:
	if not player.has_animation(anim_name):
		push_warning("dancekit: no animation named '%s' to add beat keys to" % anim_name)
		return false
	var anim := player.get_animation(anim_name)
	if anim.has_meta(TRACK_META):
		return true  # already done (extension and post-import script both ran)
	var track := anim.add_track(Animation.TYPE_METHOD)
	anim.track_set_path(track, NodePath("."))  # relative to the player's root_node: the scene root
	var times: Array = markers.get("beat_times", [])
	var strength: Array = markers.get("beat_strength", [])
	var downbeats := {}
	for i in markers.get("downbeat_indices", []):
		downbeats[int(i)] = true
	for i in times.size():
		var t := float(times[i])
		if t > anim.length + 0.0001:
			break
		var s := float(strength[i]) if i < strength.size() else 1.0
		anim.track_insert_key(track, t, {"method": METHOD, "args": [i, downbeats.has(i), s]})
	anim.set_meta(TRACK_META, markers)
	return true
