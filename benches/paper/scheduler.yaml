# The paper's Ablation III (semantic scheduling: Always / Fixed N=10 / On-Demand) and its latency
# breakdown, with the real YOLOv8n-seg on people_photo (person photos a COCO model detects).
# on_demand is the run profile (the paper's rule plus the staleness trigger and the 3-keyframe
# warm-up); on_demand_paper is the paper's rule alone, and fixed_10 has no warm-up either. The model path is relative to this file (the shared folder beside the
# repository); benches/paper_tables.py --seg-model overrides it.
name: scheduler
sequences:
  - {synth: people_photo, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
variants:
  always:
    mp: {scheduler: {policy: always}}
  fixed_10:
    mp: {scheduler: {policy: fixed_n, fixed_interval: 10, warmup_keyframes: 0}}
  on_demand: {}
  on_demand_paper:
    mp: {scheduler: {staleness_trigger: 0, warmup_keyframes: 0}}
priors:
  - {source: seg-model, path: ../../../shared/models/yolov8n_seg_320.onnx, name: yolov8n}
