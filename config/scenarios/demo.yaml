# make demo's scene: one water bottle in the middle of the grid (the reference's showcase grasp).
#   roslaunch vs_grasping sim_grasp.launch scenario:=demo
# Units: m, rad.
name: demo
description: "one water bottle, middle of the grid"
table_height: 0.74          # m
seed: 0
trials:
  - {object: water_bottle, class: bottle, position: [0.0, 0.10], yaw: 0.0}
