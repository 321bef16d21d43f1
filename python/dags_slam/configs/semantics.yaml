# Instance priors (python/dags_slam/semantics). Every default of the backends, providers and
# corruption protocol; tests/semantics/test_config.py checks the code uses these values.

yolo_seg:
  conf: 0.5            # proposed: confidence threshold (the reference boxes in shared/data/images use > 0.5)
  iou: 0.45            # proposed: class-aware NMS IoU (0.7, ultralytics' default, keeps a duplicate person in bus.jpg)
  mask_threshold: 0.5  # ultralytics: sigmoid mask threshold
  max_det: 100         # proposed: instances per frame
  box_format: auto     # proposed: pixel / normalized decided from the outputs (anchor centres <= 2 -> normalised)

detector:
  conf: 0.5            # proposed: objectness x class score threshold
  iou: 0.45            # YOLOX demo default NMS IoU
  max_det: 100         # proposed

depth_refine:          # the object's depth cluster inside a detector box (proposed, see docs/semantics.md)
  method: fit          # proposed: "fit" scores candidate clusters by box fit minus spill outside the box (people_photo mask recall 0.83 vs 0.62 for "centre")
  centre_fraction: 0.4 # proposed: central window (share of box width/height) giving the first candidate / the "centre" reference depth
  bin_m: 0.02          # proposed: depth histogram bin (m)
  gap_m: 0.10          # proposed: an empty depth run wider than this ends the cluster (m)
  max_extent_m: 0.4    # proposed: cluster reaches at most this far from the reference depth (m)
  min_bin_fraction: 0.005  # proposed: a bin counts as populated above this share of the box's valid pixels (0.002: people_photo mask recall 0.66 vs 0.75; 0.01 costs walking_xyz mask IoU 0.889 -> 0.864)
  close_px: 5          # proposed: closing kernel bridging missing-depth holes (px)
  min_valid: 0.1       # proposed: below this share of valid depth in the box, the box is the mask
  peak_bin_m: 0.05     # proposed: histogram bin for candidate cluster depths (m)
  min_peak_fraction: 0.05  # proposed: a histogram peak must hold this share of the box's valid pixels
  max_candidates: 5    # proposed: nearest peaks tried besides the centre median
  ring_fraction: 0.08  # proposed: width of the band outside the box (share of box size) where a cluster must not spill
  min_component_fraction: 0.02  # proposed: components under this share of the box area are dropped
  accept_score: 0.5    # proposed: the nearest cluster scoring this (box fit - spill) wins (a shelf around a person also fits the box)

corruption:            # paper's corrupted-prior protocol; strengths are ours (paper gives none)
  mild:   {dilation_px: 5,  dropout: 0.10, delay: 1}   # proposed
  severe: {dilation_px: 15, dropout: 0.30, delay: 3}   # proposed
