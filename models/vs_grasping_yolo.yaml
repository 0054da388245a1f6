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
sha256: b115d005069705419eb4353e59980b46cc874f7c2ac28032e7b879e3fd172192
training:
  command: rosrun vs_grasping train_detector --out /work/main/models --time-limit 30
  seed: 0
  epochs_run: 13
  iterations: 2587
  batch: 16
  lr: 0.003
  threads: 1
  time_limit_min: 30.0
  data_minutes: 7.8
  train_minutes: 30.0
  train_and_export_minutes: 30.2
  wall_minutes: 38.0
  torch: 2.13.0+cpu
dataset:
  train_images: 3200
  heldout_images: 320
  train_labels:
    bottle: 1364
    cup: 3648
    orange: 1249
  heldout_labels:
    bottle: 114
    cup: 357
    orange: 114
  renderers:
    egl: 2400
    tiny: 800
  seeds:
    train_egl: 1
    train_tiny: 2
    heldout_egl: 3
    heldout_tiny: 4
  excluded: the 45 benchmark scenes (each object alone at each grid position, yaw 0)
heldout_metrics:
  mAP50: 0.9813
  AP50_per_class:
    bottle: 0.9607
    cup: 0.9927
    orange: 0.9906
  images: 320
  iou_threshold: 0.5
  score_threshold: 0.001
  nms_iou: 0.6
