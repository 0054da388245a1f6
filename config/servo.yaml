# servo_node parameters (private, read once at start, validated: an out-of-range value, a value of
# the wrong type or an unknown key stops the node with a message naming it and its unit).
# Loaded by launch/servo.launch. The values are the defaults of vs_grasping::servo::ServoParams
# (include/vs_grasping/servo_params.h) and of the node; a key left out keeps that default.
# Frames: "camera" = camera_rgb_optical_frame (z forward), "0" = the arm root j2s6s300_link_base.

# --- kinematic model (from the robot_description the stack BELIEVES) ---------------------------
root_link: j2s6s300_link_base    # arm root, frame 0 of the KDL chain and of T_c^0
tip_link: hand_tool              # the hand point h (centre between the closing fingers)
camera_frame: camera_rgb_optical_frame   # frame_id required on hand_pose and target_point

# --- control law: v^0 = -k R_c^0 (h^c - g^c) (reference eq. 5.2), qdot = J#(q) [v; w] -----------
# gain k, 1/s. Why 3 (the reference used 12): the command is recomputed only at the 15 Hz camera
# rate and held in between (zero-order hold: ~33 ms average delay) and tag detection adds ~50 ms,
# so the loop sees an effective delay tau ~ 0.085 s. A P loop with delay tau has no overshoot for
# k tau < 1/e (k < 4.4 here) and oscillates beyond; k = 12 gives k tau ~ 1 (under-damped, only
# hidden by the speed cap). k = 3 keeps the error decreasing monotonically and still closes the
# last 8 cm in ~1 s (bench_servo: 0.9 s to 1 cm, 1.4 s to 1 mm on the kinematic plant, 50 ms
# latency). Raise it only together with a faster camera or a lower latency.
gain: 3.0
adaptive_gain: false       # true: vpAdaptiveGain lambda(|e|) with the three values below instead of gain
gain_at_zero: 4.0          # 1/s, lambda at |e| = 0 (keep < 4.4, see gain)
gain_at_infinity: 2.0      # 1/s, lambda for large |e|
gain_slope_at_zero: 40.0   # 1/(s m), d lambda / d|e| at 0
rotation_gain: 2.0         # 1/s, theta-u rotation towards the goal's desired_orientation (use_rotation goals)
orientation_hold_gain: 1.0 # 1/s, translation-only goals: keeps the hand at its orientation at start (0 = the reference's w = 0)

# --- Cartesian speed caps (applied to [v; w] before the inverse kinematics, direction kept) ----
max_linear_speed: 0.10     # m/s of the hand point (Kinova Gen2 spec max 0.2; 0.1 gives 1 cm of travel per 0.1 s timeout)
max_angular_speed: 0.5     # rad/s of the hand

# --- inverse differential kinematics: SVD pseudo-inverse, damped near singularities -------------
singular_value_threshold: 0.05  # m/rad, damping starts when the smallest singular value of J drops below this
max_damping: 0.05               # m/rad, damping lambda at a singular value of 0 (lambda^2 = (1 - (s/eps)^2) lmax^2)

# --- joint limits (the whole joint velocity vector is scaled, never single joints) --------------
max_joint_speeds: []       # rad/s per chain joint j1..j6; [] = the URDF <limit velocity> (36 deg/s j1-j3, 48 deg/s j4-j6)
joint_speed_fraction: 1.0  # fraction (0, 1] of those limits actually used
joint_limit_margin: 0.15   # rad inside a position bound where motion towards it is slowed linearly; stopped at the bound

# --- termination --------------------------------------------------------------------------------
stopping_distance: 0.01    # m, SUCCESS when |h - g| < this (goal field 0 = this value; the reference's 1 cm)
stopping_angle: 0.05       # rad, use_rotation goals also need the orientation error below this
servo_timeout: 30.0        # s of sim time, SERVO_TIMEOUT when not done by then (goal field 0 = this value)
limit_window: 1.0          # s, a joint-limit or singularity limit active this long without progress -> KINEMATIC_LIMIT
min_progress: 0.001        # m, error decrease that counts as progress within limit_window

# --- never move blind ---------------------------------------------------------------------------
# Staleness is measured from a message's ARRIVAL at servo_node (ROS clock = sim time), not from its
# header stamp (capture time): the camera delivers a frame every 1/15 s = 0.067 s, and the marker
# tracker adds its processing latency (~30-60 ms), so just before the next pose arrives the
# previous one was captured 0.067 s + latency ago: with a capture-stamp age and a 0.1 s timeout,
# any latency above 33 ms would zero the arm between every pair of frames. Measured from arrival,
# 0.1 s = one camera period plus 33 ms of jitter: one missed frame (no new pose for 0.1 s) zeroes
# the command on the next control tick (within 1/control_rate = 0.01 s), and the status turns
# MARKER_LOST (hand) / NO_TARGET (target) / NO_JOINT_STATE (/joint_states). The capture stamp is
# still checked, separately, by max_measurement_latency.
measurement_timeout: 0.1   # s since the last hand_pose / target_point / joint state arrived; older = stale, command zero
max_measurement_latency: 0.25  # s, arrival minus header.stamp: an older message (a lagging tracker) is refused as
                           # invalid (command zero at once); 0.25 s + the 33 ms hold keeps k tau < pi/2 (stable at k = 3).
                           # A zero stamp, a wrong frame_id or a non-finite position is refused the same way.
lost_abort_time: 2.0       # s a run waits, command zero, for stale input to come back before it ends with that code
max_tf_age: 0.5            # s, T_c^0 (root_link <- camera_frame, through the head pan joint) older than this is invalid

# --- node ---------------------------------------------------------------------------------------
control_rate: 100.0        # Hz of sim time: joint velocity commands (held between measurements) and servo_status
