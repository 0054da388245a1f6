# Scene map and pregrasp planning parameters (octomap_builder, pregrasp_planner).
# Loaded into each node's private namespace by launch/planning.launch; read once at start-up and
# validated (vs_grasping.planning.params). Units in the comments; angles in rad.
# pregrasp_planner's own ~octomap_service, ~aim_head and ~camera_frame (the head camera's optical
# frame, default camera_rgb_optical_frame) are set by planning.launch's arguments of those names.
octomap:
  frame_id: base_link          # map frame
  resolution: 0.015            # m, voxel edge
  max_range: 2.5               # m, longest ray inserted
  stride: 1                    # use every n-th pixel row and column (1 = all)
  body_margin: 0.03            # m, inflation of the robot's link shapes for the self filter
  bounds_min: [-0.5, -1.2, 0.0]   # m, map box in base_link
  bounds_max: [1.6, 1.0, 1.6]     # m
  prob_hit: 0.7                # OctoMap sensor model, probability of a hit
  prob_miss: 0.4               # probability of a miss
  integrate_every: 1           # integrate every n-th depth frame
  marker_rate: 1.0             # Hz, occupied voxel MarkerArray (0 = only after each change)
  tf_timeout: 0.2              # s, wait for the camera / link transforms of a frame
  save_path: /tmp/vs_grasping_scene.bt   # default file of the save service
  support_surface:             # table top from the same depth points (octomap_builder/support_surface)
    enabled: true              # feed and fit the estimator
    points_per_frame: 4000     # random subsample of each frame's points in the height range
    voxel_size: 0.01           # m, the kept cloud holds the newest point per voxel of this edge
    max_points: 30000          # points kept (oldest frames dropped first)
    distance_threshold: 0.008  # m, RANSAC and least-squares inlier band
    ransac_iterations: 500     # per RANSAC round
    max_planes: 5              # RANSAC rounds (walls and box sides are taken out in turn)
    max_tilt_deg: 10.0         # deg, largest angle between the plane's normal and base_link z
    min_inliers: 400           # points a plane patch needs (400 at 1 cm voxels: 0.04 m^2)
    min_height: 0.3            # m, lowest base_link z considered (the floor stays out)
    max_height: 1.2            # m, highest
    patch_cell: 0.03           # m, xy grid cell splitting a plane into connected patches
    query_margin: 0.15         # m, a query point's xy may lie this far outside a patch's extent
    seed: 0                    # RANSAC and subsampling RNG seed

collision:
  margin: 0.01                 # m, clearance to voxels and the body beyond the conservative shapes
  self_margin: 0.0             # m, clearance between arm links
  edge_step: 0.02              # m, max motion of any arm point between checked configurations on an edge
  edge_resolution: 0.02        # rad, max joint step between checked configurations if edge_step is 0

pregrasp:
  table_height: 0.74           # m, PRIOR table top in base_link: used only when octomap_builder has no support surface under the object (warned); the measured plane is used otherwise
  surface_service: octomap_builder/get_support_surface   # support plane under the object point ("" = none: the prior)
  surface_timeout: 2.0         # s, wait for that service
  height_threshold: 0.04       # m, object point above the table: > horizontal wrist, else angled
  standoff: 0.08               # m, pregrasp distance before the object's near side along the approach
  angled_pitch: 0.6            # rad, approach pitch (down) of the angled-wrist pregrasp
  yaw_offsets: [0.0, 0.2, -0.2, 0.4, -0.4, 0.6, -0.6, 0.8, -0.8]   # rad, candidate yaw about the object
  pitch_offsets: [0.0, 0.2, -0.2, 0.4, 0.6, 0.97]         # rad, candidate wrist pitch offsets (0.6 + 0.97 = top-down for low objects)
  roll_offsets: [0.0, 3.14159265, 0.35, -0.35, 3.49159265, 2.79159265, 0.7, -0.7]  # rad, wrist roll
  flip_deviation: 2            # deviation units of a wrist flipped by pi (thumb on the other side): tried after the unflipped hand
  limit_margin: 0.1            # rad, IK solutions this far inside the joint limits
  ik_time_budget: 0.01         # s of CPU time per IK call
  head_pan_offset: -0.15       # rad, head turned this much right of the object (wrist in view)
  min_tag_cos: 0.4             # cos of the largest tag-to-camera angle (0.4 = 66 deg)
  fov_margin: 25.0             # px, tag and object point this far inside the image
  tag_half_size: 0.025         # m, half the wrist tag plate's edge: all four corners must be in the image
  tag_corner_margin: 5.0       # px, by this much (the detector drops a tag cut by the image border)
  max_grasp_depth: 0.03        # m, the object's near side at most this far behind hand_tool (finger bases 4.5 cm behind it): wide objects are grasped less deep
  table_clearance: 0.005       # m, lowest finger point (open to half closed) above the table top; low objects' grasps are raised to keep it
  top_margin: 0.01             # m, such a raised grasp stays this far below the object's top
  lift_step: 0.004             # m of that raise per deviation unit: a grasp closing above a round object's centre squeezes it out (0 = raising is free)
  max_side_raise: 0.4          # a raise's part across the approach (raise x cos pitch) over the object's radius, beyond which the candidate comes after all others: a near-horizontal hand raised high on a tall object closes on its upper part, which slips out
  side_raise_deviation: 50     # deviation units added for that (0 = no such rule)
  lift_check: 0.06            # m, the verification lift straight up from the grasp must be reachable (grasp.yaml lift_height)
  handle_clearance: 0.012      # m, closing finger points (closures 0-50 at the grasp, open along the approach) this far from a measured handle's box
  handle_root_clearance: 0.0   # m, the finger roots' points (moving at most handle_root_motion while closing) this far from it: a handle in front of the palm, between the roots, is only pushed by the palm
  handle_root_motion: 0.006    # m, a finger point moving at most this much from closure 0 to 50 is a root
  handle_deviation: 50         # deviation units added to a candidate whose fingers come closer (tried after every other one; 0 = handle ignored)
  handle_root_spread: 0.05     # m, such fallbacks ranked by the handle's distance to the roots: one more deviation unit per handle_root_step closer than this (0 step = ranked equally)
  handle_root_step: 0.01       # m
  handle_yaws: [0.0, 0.3, -0.3]   # rad, extra approach yaws along a measured handle's direction (handle behind the object)
  handle_closures: [0.0, 10.0, 20.0, 30.0, 40.0, 50.0]   # finger closures (0-100) checked against the handle at the grasp
  body_tolerance: 0.003        # m, open fingers (grasp and approach) this far inside the measured body at most, else rejected (a finger on the rim)
  measure_shape: true          # measure the object's radius, top and handle in the map (planning/object_shape.py); its radius replaces half_depth
  object_shape:                # that measurement (m, rad)
    search_radius: 0.10        # m, xy around the prior centre
    handle_margin: 0.003       # m, a handle voxel's whole cell lies this far outside its layer's body circle
    handle_window: 1.0         # rad, angular width of the handle's window
    min_handle_points: 4       # voxels a handle needs (an orange's sweep map put 2-3 beside it; mugs' handles 4-13)
    min_handle_extent: 0.003   # m, the handle's outermost voxel's inner side this far beyond the body's radius (a sphere's pole voxels: none; mug handles 4-16 mm)
    handle_share: 0.6          # fraction of the voxels outside the body the window must hold
    radius_percentile: 75.0    # percentile over the layers of the per-layer body radius (a sphere's equator, a tapered cup's rim; not a handle's layer)
  half_depth:                  # m, object half depth along the approach per class: the prior when the map shows no body
    bottle: 0.0325
    cup: 0.04
    orange: 0.0375
    default: 0.035
  exclusion_radius: 0.13       # m, map sphere around the target ignored for planning when its shape was not measured
  exclusion_margin: 0.03       # m, with a measured shape only its body (cylinder, plane to top) and handle box grown by this are ignored: a neighbour closer than the sphere stays an obstacle

planner:
  timeout: 2.0                 # s of CPU time, RRT-Connect (load does not shrink the search)
  range: 1.0                   # rad, RRT-Connect step (longest tree edge)
  continuous_slack: 1.5708     # rad, continuous joints bounded to [min(start, goal) - s, max + s]
  simplify_steps: 10           # partial-shortcut candidates per round after vertex reduction (0 = vertex reduction only)
  smooth_steps: 2              # corner-cutting passes over the simplified path
  speed_scale: 0.95            # fraction of the Kinova joint speed limits (36 / 48 deg/s)
  accel_time: 0.25             # s, a joint reaches full speed in this (2.4 / 3.2 rad/s^2 at 0.95 of 36 / 48 deg/s, as the arm's straight lines)
  timing: time_optimal         # time_optimal (TOPP-RA within the speed and acceleration limits) | trapezoid (along the path, every joint held below its limit where another is the slowest)
  dense_step: 0.05             # rad, between timed trajectory points
  attempts: 3                  # replans when the final edge check rejects a path
  best_of: 4                   # RRT-Connect runs whose checked, timed paths are compared: the fastest is executed (issue 18: on the smoke pregrasp problems 2.94 s -> 2.61 s (3 runs) / 2.54 s (5) of motion for 0.04 -> 0.13 / 0.19 s CPU; 1 = the first path). Not when the direct joint line is free
  seed: 1                      # OMPL RNG seed
  start_escape: 0.15           # rad, largest joint change to a free configuration when the model calls the arm's start in collision (stale voxels, conservative shapes); the plan starts with that move (0 = refuse)

execution:
  goal_tolerance: 0.0175       # rad, max |q - q_goal| at the end (trajectory action)
  arrival_tolerance: 0.03      # rad, max |q - q_pregrasp| from /joint_states after execution
  approach_retract: 0.06       # m, the path goes to this far behind the pregrasp along the approach, then straight in (the map near the target is left out, so a free path could sweep the open fingers into the object); 0 = straight to the pregrasp
  ready_seed: true             # seed IK with the 'ready' pose of config/arm_poses.yaml

standing_pose:                 # where the mobile base should stand for an object out of comfortable reach (pregrasp_planner ~choose_standing_pose; planning/standing_pose.py): poses parallel to the perceived table near edge, the most qualifying pregrasp candidates
  standoff_min: 0.30           # m, base_link origin to the table's near edge line, closest: >= footprint_radius + footprint_margin
  standoff_max: 0.60           # m, farthest
  standoff_step: 0.10          # m, between the standoffs tried (on steps through the one that puts the object at sweet_spot; the current one and the range's ends too)
  footprint_radius: 0.25       # m, the MBot base's collision cylinder about base_link (urdf/mbot_kinova.urdf.xacro; torso and arm mount lie inside it)
  footprint_margin: 0.05       # m, kept free between that footprint and the table edge
  lateral_range: 0.50          # m, slides along the edge, this far either side of where the base stands
  lateral_step: 0.10           # m, between the slides tried (on steps through the one that puts the object at sweet_spot)
  max_move: 0.70               # m, largest base_link translation considered
  min_gain: 2                  # qualifying candidates a move must add to the count from here, else STAY
  candidates_cap: 5            # qualifying candidates counted per pose at most (a pose with this many is as good as any)
  candidates_max: 40           # candidates IK-checked per pose at most, by deviation from the reference rule
  sweet_spot: [0.60, -0.10]    # m, base_link xy where the object is best placed (the reach grid's middle): poses bringing it closer are counted first
  max_poses: 30                # poses counted at most, the current one included
  time_budget: 3.0             # s of the choosing thread's CPU time, no new pose is counted after this (the one being counted finishes; CPU time as the IK and RRT-Connect budgets: load does not change the answer)
