"""What a flight becomes for people: plots, camera framing, video, glTF, the web viewer and Blender."""
