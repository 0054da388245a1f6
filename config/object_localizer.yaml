# object_localizer parameters (private; loaded by launch files with <rosparam>). Read once at
# start into vs_grasping/perception/object_stream.py's LocalizerParams and validated; a bad value,
# an unknown or mistyped key, or a missing/malformed model stops the node with a message.
# Algorithm: vs_grasping/perception/localizer.py; detector: vs_grasping/perception/detector.py.

# --- detector
model: models/vs_grasping_yolo.onnx   # path (relative to the package root, or absolute) of a YOLOv8-layout ONNX model ([1, 4+nc, N] output); a COCO YOLOv8/YOLO11 export works too
metadata: ""                          # sidecar YAML with 'names' and 'imgsz'; "" = <model>.yaml if present, else the ONNX metadata
target_class: ""                      # class to localize at start (COCO name: bottle, cup, orange); "" = idle until a String arrives on object_localizer/target_class
score_threshold: 0.25                 # [0, 1], minimum class score of a box
nms_iou: 0.45                         # (0, 1], IoU above which a lower-scored box of the same class is dropped
threads: 1                            # ONNX Runtime intra-op threads (CPU cores), [1, 64]

# --- depth and ray (reference system)
central_fraction: 0.5                 # (0, 1], side of the sampled central region / side of the box
depth_percentile: 25.0                # [0, 100], percentile of the valid depths in that region
near_side: true                       # with the camera's pose in base_link (tf): g is the near side of the object measured horizontally along the line of sight (the box-centre ray's point there), not the z percentile above (z shrinks up an upright side when the camera looks down: the bottle's g lay ~1 cm in front of it, the orange's ~1 cm behind its near side); false or no tf: the z percentile (reference)
near_side_band: 0.25                  # (0, 1], width of the band (centred in the box, its whole height) whose rows' median horizontal distances are taken / the box's width
near_side_percentile: 10.0            # [0, 100], percentile of those row medians: the widest section's near side (a sphere's equator, a tapered cup's rim), a few nearer rows (a handle's end) outvoted
min_depth_pixels: 20                  # px, fewer valid depth pixels there: NO_VALID_DEPTH
min_depth: 0.1                        # m, depths at or below are invalid (zeros, noise)
max_depth: 10.0                       # m, depths at or above are invalid

# --- clutter: several boxes of the class (perception/localizer.py, "Clutter")
association_distance: 0.06            # m, horizontal in base_link: a box whose point is this close to the chosen object's is that object (less than the objects' spacing, more than the view-to-view spread of g)
switch_margin: 0.03                   # m, another box replaces the chosen object only if this much nearer the robot (horizontal distance from base_link's origin) ...
switch_frames: 3                      # images, ... in this many consecutive images (a flicker never switches; a farther box never does)
self_filter_fraction: 0.5             # [0, 1], a box whose central region the hand covers by more than this never replaces the chosen object (a false box on the robot's own fingers while the arm approaches); the chosen object is still followed when the hand covers it
class_vote_fraction: 0.5              # [0, 1), a box of the requested class is a candidate only while its object (base_link, within association_distance) was called that class in more than this part of the images that saw it; an object chosen before that loses the vote is dropped (an unseen bottle called a cup from one view); 0 = off

# --- approach handling
target_tracking: false                # false: g locked once the hand is within approach_distance (reference system); true: keep measuring, mask the hand, gate outliers, hold
approach_distance: 0.15               # m, hand-to-g distance that locks g (tracking off) / counts as "hand near" (tracking on)
gate_distance: 0.04                   # m, tracking on: a new g farther than this from the last good one is an outlier (held)
occlusion_limit: 0.25                 # [0, 1], tracking on: hand region covering more of the box's central region holds g
reacquire_frames: 10                  # images, tracking on: this many agreeing, unoccluded outliers replace the held g (object moved)
hold_timeout: 2.0                     # s, tracking on: object unseen and hand away for longer: NOT_DETECTED
hand_frames: [hand_visual, hand_tool] # tf frames of the hand point, first one available wins (marker tracker, then kinematics)
hand_spheres:                         # [x, y, z, radius] m in the hand frame (z = approach): the region masked around the fingers and wrist
  - [0.0, 0.0, 0.0, 0.08]
  - [0.0, 0.0, -0.10, 0.07]
  - [0.0, 0.0, -0.20, 0.06]
hand_max_age: 0.5                     # s, a hand transform older than this (vs the image stamp) is not used

# --- output
publish_debug_image: false            # publish object_localizer/debug_image (rgb8, annotated) when someone subscribes
max_rate: 0.0                         # Hz, process at most this many image pairs per second (wall time); 0 = every pair

# --- input
sync_slop: 0.02                       # s, [0, 0.5]: RGB and depth images pair when their stamps differ by at most this (message_filters.ApproximateTimeSynchronizer); 0.02 takes openni2's up-to-half-a-frame offsets at 30 Hz, 0 = identical stamps only (simulator, RealSense aligned depth)
