# Detector metadata, written by train_detector (see its docstring).
names:
- bottle
- cup
- orange
imgsz:
- 256
- 320
input: RGB, float32 in [0, 1], NCHW, letterboxed (pad 114), INTER_AREA when shrinking
output: '[1, 4 + nc, N]: cx, cy, w, h (input px), class scores (sigmoid)'
architecture:
  family: TinyYolo (vs_grasping.training.yolo_model)
  widths:
  - 8
  - 16
  - 32
  - 48
  - 64
  head_convs: 1
  strides:
  - 8
  - 16
  - 32
  parameters: 303645
licence: BSD-3-Clause (trained by the package's own code on its own renders)
sha256: 9e4152722214fbe3fc178f3523079a9855f1487076fd2b0140a68675c8de8d83
training:
  command: rosrun vs_grasping train_detector --out models --train-images 2000 --heldout-random-images
    160 --init models/vs_grasping_yolo.onnx --lr 0.001 --time-limit 40
  export_command: rosrun vs_grasping train_detector --out models --train-images 2000 --heldout-random-images
    160 --init models/vs_grasping_yolo.onnx --lr 0.001 --time-limit 40 --stages export
  seed: 0
  epochs_run: 13
  iterations: 1606
  batch: 16
  lr: 0.001
  threads: 1
  time_limit_min: 40.0
  init:
    file: vs_grasping_yolo.onnx
    sha256: b115d005069705419eb4353e59980b46cc874f7c2ac28032e7b879e3fd172192
  data_minutes: 6.5
  train_minutes: 40.0
  train_and_export_minutes: 42.4
  wall_minutes: 48.9
  torch: 2.13.0+cpu
dataset:
  train_images: 2000
  heldout_images: 320
  train_labels:
    bottle: 827
    cup: 2284
    orange: 760
  heldout_labels:
    bottle: 137
    cup: 332
    orange: 126
  renderers:
    egl: 1500
    tiny: 500
  seeds:
    train_egl: 1
    train_tiny: 2
    heldout_egl: 3
    heldout_tiny: 4
    heldout_random: 5
  heldout_random_images: 160
  randomised: 'training and heldout_random: instances of the benchmark objects'' classes with random sizes,
    colours, bands, handles, tapering (dataset.randomised_spec; 25% the catalogue objects themselves),
    table heights 0.58-0.88 m (35% 0.74 m); heldout: the benchmark objects on the simulator''s table'
  data_version: 2
  excluded: the 45 benchmark scenes (each object alone at each grid position, yaw 0) and the evaluation-only
    objects (small_bottle, short_mug, paper_cup)
heldout_metrics:
  mAP50: 0.9553
  AP50_per_class:
    bottle: 0.9303
    cup: 0.968
    orange: 0.9677
  images: 320
  iou_threshold: 0.5
  score_threshold: 0.001
  nms_iou: 0.6
heldout_random_metrics:
  mAP50: 0.9004
  AP50_per_class:
    bottle: 0.8096
    cup: 0.8931
    orange: 0.9984
  images: 160
  iou_threshold: 0.5
  score_threshold: 0.001
  nms_iou: 0.6
bench:
  detector_model: vs_grasping_yolo.onnx
  model_sha256: 9e4152722214fbe3
  score_threshold: 0.25
  nms_iou: 0.45
  unseen_seed: 100
  ap50_unseen_bottle: 0.8898
  ap50_unseen_cup: 0.7595
  map50_unseen: 0.8246
  ap50_unseen_small_bottle: 0.9879
  recall_unseen_small_bottle: 0.876
  ap50_unseen_short_mug: 0.996
  recall_unseen_short_mug: 0.9847
  ap50_unseen_paper_cup: 0.7597
  recall_unseen_paper_cup: 0.6667
  map50_unseen_alone: 0.94
  map50_unseen_distractors: 0.7679
  map50_unseen_mixed: 0.7977
  unseen_scenes: 300
  unseen_labels: 410
  unseen_table_height_min: 0.604
  unseen_table_height_max: 0.8485
  benchmark_scene_detection_rate: 1.0
  benchmark_scenes_detected: 45
  benchmark_scenes: 45
  benchmark_scene_min_score: 0.8351
  benchmark_scene_wrong_class: 0
  benchmark_detected_water_bottle: 9
  benchmark_detected_tall_mug: 9
  benchmark_detected_coffee_cup: 9
  benchmark_detected_espresso_cup: 9
  benchmark_detected_orange: 9
