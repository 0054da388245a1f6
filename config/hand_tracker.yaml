# marker_tracker: the wrist tag bundle tracker (vs_grasping.nodes.marker_tracker, core in
# vs_grasping.perception.hand_stream and .hand_tracker). Loaded into the node's private namespace
# by launch/marker_tracker.launch. Read once at start into hand_stream.MarkerTrackerParams and
# validated; a bad value, an unknown key or a mistyped one stops the node with a message naming it.

# --- the tag bundle -----------------------------------------------------------------------
tag_size: 0.04                  # m, edge of each tag's black square (urdf/wrist_tags.xacro tag_size)
tag_family: "36h11"             # AprilTag family: 36h11 | 25h9 | 16h5 | 36h10
tag_links: [wrist_tag_0, wrist_tag_1, wrist_tag_2]   # URDF link of the tag with id 0, 1, 2 (index = id); id 0 is the main tag
mount_link: j2s6s300_link_6     # URDF link the tags are fixed to (the tags' poses come from robot_description)
tool_link: hand_tool            # URDF link whose pose is published (the hand point h)
bundle_file: ""                 # path of a bundle YAML (TagBundle.to_dict layout, m and quaternions) used instead of robot_description; "" = URDF

# --- inputs and outputs ---------------------------------------------------------------------
use_depth: true                 # bool, subscribe to the registered depth image (flip test, range refinement)
sync_slop: 0.02                 # s, largest stamp difference between an RGB and its depth image
publish_tf: true                # bool, broadcast tf <image frame> -> child_frame when the pose is valid
child_frame: hand_visual        # tf frame name of the measured hand point
debug_image: false              # bool, publish marker_tracker/debug_image (rgb8, tags and hand axes drawn)

# --- the tracker core (HandTrackerConfig) ---------------------------------------------------
tracker:
  tag_backend: aruco            # aruco (OpenCV) | apriltag (AprilTag 3 library, python3-apriltag, aruco with a warning where missing; ~0.7x the whole-frame time, misses tags > ~65 deg off face-on)
  apriltag_decimate: 2.0        # 1, apriltag backend: quads are found on the image shrunk by this factor, decoded at full size (1 = full size .. 4)
  corner_refinement: edges      # edges (sub-pixel edge lines) | subpix (cv2.cornerSubPix) | none
  min_tag_side_px: 10.0         # px, smaller tags are ignored
  min_tag_aspect: 0.3           # 1, tags more foreshortened than this (~cos of the viewing angle; 0.3 = 72 deg) are ignored
  threshold_window_min_px: 5    # px, aruco backend: smallest adaptive threshold window (odd)
  threshold_window_max_px: 15   # px, largest one (windows are tried in 10 px steps)
  max_view_angle: 1.4835        # rad (85 deg), a pose that shows a seen tag more obliquely (or from behind) is impossible
  max_reprojection_error: 1.5   # px, RMS over the corners above which the pose is REJECTED
  use_depth_for_flip: true      # bool, settle the single-tag ambiguity with the depth image's plane normal
  min_depth_points: 20          # pixels of valid depth needed inside a tag for the plane fit
  max_plane_residual: 0.004     # m, RMS off-plane distance above which the tag's depth is not trusted
  max_depth_normal_error: 0.349 # rad (20 deg), the depth plane settles a flip only if a hypothesis's tag normal is this close to it
  prior_max_age: 0.5            # s, the previous pose is used (flip test, search window) only if this recent
  ambiguity_ratio: 4.0          # 1, without depth or prior, a single-tag pose needs the other hypothesis this many times worse
  ambiguity_tolerance: 0.005    # m, hypotheses whose hand points are closer than this are not ambiguous
  depth_refine: true            # bool, move the pose along the viewing ray to match the measured depth of the plates
  max_depth_discrepancy: 0.03   # m, a pose whose plates' depth disagrees more with the image is REJECTED
  roi_tracking: true            # bool, search first around the previous pose's projection (faster)
  roi_margin: 0.6               # 1, that window is the projected bundle's box grown by this fraction per side
