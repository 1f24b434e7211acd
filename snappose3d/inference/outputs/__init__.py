"""What ``snappose3d predict`` writes: the JSON document, pictures, video and the viewer page."""
