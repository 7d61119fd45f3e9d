@tool
extends EditorScenePostImport
## Alternative to the GLTFDocumentExtension: a post-import script that reads the
## sidecar <clip>.beats.json beside the imported .glb/.gltf and adds the same
## method-track keys (see dancekit_beats.gd). Set it as the scene's
## "Import Script" in the Import dock.
##
## NOT RUN HERE: written against the Godot 4 API documentation, never executed
## by the dancekit tests.


func _post_import(scene: Node) -> Object:
	var sidecar := get_source_file().get_basename() + ".beats.json"
	if not FileAccess.file_exists(sidecar):
		return scene
	var markers = JSON.parse_string(FileAccess.get_file_as_string(sidecar))
	if not (markers is Dictionary):
		push_warning("dancekit: %s is not a beat-markers object" % sidecar)
		return scene
	var players := scene.find_children("*", "AnimationPlayer", true, false)
	if players.is_empty():
		return scene
	var player := players[0] as AnimationPlayer
	for anim_name in player.get_animation_list():
		DancekitBeats.add_beat_tracks(player, anim_name, markers)
	return scene
