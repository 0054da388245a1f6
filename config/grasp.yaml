# grasp_manager parameters (private; loaded by launch/grasp_stack.launch). Read once at start and
# validated (vs_grasping.executive.grasp_states.GraspConfig; the node's own keys at the end:
# nodes/grasp_manager.py's GraspManagerParams): an unknown key, a mistyped value or a value out
# of range stops the node with a message naming it. Angles in rad, distances in m, times in s of
# ROS time (= sim time in simulation).

# --- sweep and aim (reference Algorithm 1: sweep_head, turn_head_to_object)
sweep_pans: [-0.6, -0.2, 0.2]   # rad, head pans of the mapping sweep (the table spans about -0.5..0.3), visited in order from the end nearer the head's pan
search_pans: [-1.0, 0.6, 1.0]   # rad, further pans looked at (mapping on) only when the sweep saw none of the class: the rest of a wide table (head limits +-1.5 rad), in order from the nearer end, up to the first pan that sees one
sweep_dwell: 0.1                # s at each pan, after head_settle: the OctoMap integrates depth meanwhile, and while the head turns (issue 18: 0.5 -> 0.25 -> 0.1)
head_settle: 0.2                # s after the head reached a pan before images count (0.3 -> 0.2)
observe_frames: 5               # detections averaged (median) for g after aiming at the object
observe_timeout: 2.0            # s to collect them; fewer are used if that is all there is
head_pan_offset: -0.15          # rad, head aimed this much right of the object so the wrist tags stay in view
plan_during_turn: true          # the pregrasp request (planning, then the arm's move) starts with the sweep's g while the head turns to the object and measures g again (issue 18); false: planned after that look
replan_distance: 0.02           # m, a re-measured g this far from the sweep's cancels that request and the pregrasp is planned again for the new g
object_separation: 0.06         # m, horizontal: sweep detections this close are one object (the nearest object to the robot, horizontal distance from base_link's origin, is grasped); re-measurements keep only detections this close to it
min_object_detections: 2        # a sweep object detected fewer times is a flicker, chosen only if no object was detected more often

# --- final approach
visual_feedback: true           # false = the reference's open-loop baseline (no servo: the hand goes to the grasp point through the believed kinematics)
target_tracking: false          # true: servo on the localizer's live g (it masks the hand, gates outliers); false: on the g measured after aiming the head, before the arm moved into the view (set by the launch files' target_tracking arg)
use_rotation: true              # servo the hand orientation to the chosen approach as well (6-DoF PBVS); false = translation only (reference eq. 5.2)
stopping_distance: 0.005        # m, servo success when |h - g| is below (the reference: 1 cm; stopping 1 cm short leaves
                                # a sphere at the fingertips, where it squeezes out: 5 mm keeps every benchmark object centred)
align_distance: 0.08            # m, first servo goal this far before the grasp point on the approach line, then along it (0 = one straight run: with a miscalibrated arm it cuts the corner into the object)
align_tolerance: 0.01           # m, |h - g| that ends that first stage
approach_overshoot: 0.004       # m, the last servo goal this far beyond the grasp point along the approach (the servo stops within stopping_distance of its goal on the way in: aimed at the grasp point itself it stopped 4-5 mm short); 0 = the grasp point, in [0, stopping_distance]
servo_timeout: 20.0             # s per servo run, then SERVO_TIMEOUT (-> next candidate)

# --- recoveries
tag_timeout: 1.5                # s to see the wrist tags after reaching the pregrasp or re-aiming
reaim_offsets: [0.15, -0.15, 0.3]  # rad, head pans tried around the believed hand when the tags are not seen
max_reaims: 3                   # head re-aims per request
max_candidates: 4               # pregrasp approaches tried per request (next-candidate recovery)
max_regrasps: 1                 # retries from a pregrasp after a grasp that was not verified
max_resweeps: 1                 # re-sweeps of the table per request when a failed grasp moved the object out of where it was (arm to rest, localizer restarted, map rebuilt)
back_off: 0.08                  # m, hand retreat along the approach before a retry

# --- grasp and verification
lift_height: 0.05               # m, lift of the lift-and-lower verification (the benchmark's success needs > 0.02, the ERL box 0.03; 0.06 -> 0.05)
lower_gap: 0.01                 # m, the object is put back this much above where it stood (it may have slipped a little in the fingers)
lift_hold: 0.15                 # s held up before the fingers are checked (0.3 -> 0.15)
empty_closure: 95.0             # finger closure 0..100: every finger at or beyond this = closed on nothing
lift_check: true                # the head camera checks that the object rose with the hand: g measured afresh before and after the lift (same camera, calibration cancels); rose less than lift_rise_fraction of the hand's rise = it stayed on the table (tipped over, the fingers on its rim short of empty_closure) -> retry / GRASP_FAILED; not seen after the lift = the fingers decide
lift_check_frames: 1            # fresh detections per look (each after the class is announced again: with the hand near, the localizer locks after one)
lift_check_timeout: 0.4         # s per look at most (the look after the lift overlaps lift_hold; an object the hand hides costs this twice: grasp_sim's bottle, 1.0 s: LIFT_AND_LOWER 3.2 s instead of ~1.1 s)
lift_check_radius: 0.12         # m, horizontal: a look keeps detections this close to where the object was before the lift (a tall mug lying on its side puts g up to ~its height away)
lift_rise_fraction: 0.5         # part of the hand's rise the object's g must rise to count as lifted
retreat: 0.10                   # m, retreat along the approach after releasing, before going to rest
rest_clearance: 0.08            # m, hand raised straight up before the move to rest until it stands this much above the grasp (clears the table and the object; what the retreat along an angled or top-down approach rose counts, issue 18)
resting_pose: resting           # named pose of config/arm_poses.yaml at the end
calibration_warning: 0.02       # m, at the pregrasp the wrist tags put the hand this far from the arm model's hand (through the believed camera): warn that the arm or camera mount moved since calibration (the servo cancels it; without online_correction planning does not)
online_correction: true         # visual servoing only: at CHECK_TAGS the tags' hand pose against the model's gives the arm's correction, used for the rest of the episode (the planner's next candidates: visibility and collisions; the head's re-aim; lift, back-off and retreat directions). The open-loop baseline never uses it
max_correction: 0.15            # m, a measured correction that moves the arm more is not applied (warned: a flipped tag pose, not a mount)
max_correction_angle: 0.35      # rad, nor one that turns it more (0.35 rad = 20 deg)
min_correction: 0.005           # m, a correction that moves the hand less than this...
min_correction_angle: 0.0175    # rad, ...and turns it less than this (1 deg) is the tags' noise: the model is kept as it is
correction_frames: 3            # tag poses averaged for the correction (the arm stands still at the pregrasp)
base_motion: true               # no pregrasp qualifies from where the robot stands (out of reach, or the object so close that the wrist tags would leave the view): REPOSITION_BASE moves the mobile base (move_base action) to a standing pose parallel to the perceived table edge with more qualifying candidates (pregrasp_planner/choose_standing_pose), then sweeps again. false: a fixed base (a robot in a tight space; a request can also ask for it: fixed_base)
max_repositions: 1              # base moves per request
tag_view_pose: tag_view         # named pose (config/arm_poses.yaml) where the wrist tags stay in view with the arm up to ~10 cm off: when no pregrasp showed the tags and no correction is known, the hand goes there once (SHOW_TAGS) to measure it; "" = never

# --- per-state timeouts, s (a state past its timeout ends the request with its failure code)
state_timeouts:
  SWEEP_HEAD: 30.0
  TURN_HEAD_TO_OBJECT: 15.0
  RESWEEP: 120.0                # the arm to rest, then the whole sweep again
  SHOW_TAGS: 90.0               # raise, the move to the tag_view pose, the looks at the hand
  REPOSITION_BASE: 120.0        # the standing-pose choice and the base's move (the sweep after it is SWEEP_HEAD's)
  MOVE_TO_PREGRASP: 90.0
  CHECK_TAGS: 20.0
  VISUAL_SERVO: 60.0
  OPEN_LOOP_APPROACH: 60.0
  CLOSE_GRIPPER: 20.0
  LIFT_AND_LOWER: 60.0
  OPEN_GRIPPER: 20.0
  RETREAT: 60.0
  GO_TO_RESTING: 90.0

# --- node
log_dir: ~/.ros/vs_grasping/episodes   # episode logs (CSV) and plots (PNG); "" = none
log_rate: 20.0                  # Hz, episode log samples
# camera_frame (default camera_rgb_optical_frame): the head camera's optical frame, a URDF link below the head pan joint (the servo target's frame, the camera <- base_link transform, the head model); set by grasp_stack.launch's camera_frame arg
arm_speed_fraction: 0.95        # fraction of the joint speed limits for the arm motions of the pipeline
action_timeout: 60.0            # s, wait for the actions of the other nodes at start-up, and slack on each motion
