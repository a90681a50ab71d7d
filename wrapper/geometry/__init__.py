"""Scene geometry: the periodic window and the full race track (rod placement, spacing schedule, bumpiness), and
their triangulated meshes (STL). See docs/geometry.md."""
from .window import WindowScene, window_scene, pitch_lcm, chain_pitch, stationary_pitch
from .track import TrackScene, track_scene, loop_frame, spine_distance, stationary_spacing, REGIONS

__all__ = ["WindowScene", "window_scene", "TrackScene", "track_scene", "loop_frame", "spine_distance",
           "stationary_spacing", "pitch_lcm", "chain_pitch", "stationary_pitch", "REGIONS"]
