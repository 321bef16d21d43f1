# System scheduling (dags-core system::SystemConfig). Every field is optional; these are the
# defaults.

# concurrent: tracking, semantic and mapping threads joined by channels (tracking goes on
# while a keyframe is segmented and mapped); deterministic: the same stages one after the
# other, each frame finished before the next (repeated runs are bit-identical).
mode: concurrent
# Keyframes waiting for the mapping thread at most; tracking waits past it.
max_mapping_queue: 2
# Frames waiting for the tracking thread at most; the caller's push waits past it.
input_queue: 2
# With another keyframe waiting, mapping ends the current keyframe's iterations once this many
# are done (0 = never cut; concurrent mode only).
backlog_iterations: 2
# Concurrent mode: tracking waits for a keyframe's requested segmentation and its MP update
# before the next frame (false: the semantic call overlaps tracking, and the frames tracked
# meanwhile read the new map points' creation prior instead of M).
wait_for_segmentation: true
# Deterministic mode: mapping iterations per input frame that the concurrent runner reaches
# (0 = off: every keyframe maps all of mapping.iterations). With it a keyframe maps
# round(rate x frames since the previous keyframe) iterations, at least backlog_iterations and
# at most mapping.iterations, the budget the back-log rule leaves it where mapping sets the
# pace, so deterministic runs model concurrent ones on the machine measured (frames counted are
# those that reached tracking; with backlog_iterations 0 there is no pacing).
deterministic_iterations_per_frame: 0.0
