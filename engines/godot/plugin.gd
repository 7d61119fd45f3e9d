@tool
extends EditorPlugin
## Registers DancekitBeats with Godot's glTF importer while the plugin is enabled.
## NOT RUN HERE (see dancekit_beats.gd).

var _extension: DancekitBeats


func _enter_tree() -> void:
	_extension = DancekitBeats.new()
	GLTFDocument.register_gltf_document_extension(_extension)


func _exit_tree() -> void:
	GLTFDocument.unregister_gltf_document_extension(_extension)
	_extension = null
