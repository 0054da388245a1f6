# One image's result of the object_localizer: the requested class's box and the target point g.
# header: stamp of the RGB image, frame_id = the camera optical frame (x right, y down, z forward).
# Status codes (`status`, with a human-readable `message`; >= 0 is not a failure):
int8 DETECTED=0        # g measured in this image
int8 HELD=1            # target_tracking on: this image's measurement was rejected (hand occlusion, outlier gate, object unseen with the hand near); the last good g is repeated
int8 LOCKED=2          # target_tracking off: g was locked when the hand approached and is repeated unchanged
int8 IDLE=3            # no class requested
int8 NOT_DETECTED=-1   # no box of the requested class above the score threshold
int8 NO_VALID_DEPTH=-2 # a box, but too few valid depth pixels in its central region
int8 UNKNOWN_CLASS=-3  # the requested class is not one of the model's classes
int8 NO_CAMERA_INFO=-4 # no camera_info received yet
int8 BAD_INPUT=-5      # image/depth size or encoding unusable

std_msgs/Header header
int8 status
string message
string class_name             # requested class (COCO name)
float32 score                 # class score of the box used, [0, 1] (0 when none)
float32[4] bbox               # x1, y1, x2, y2 of that box, px, continuous image coordinates (a ROS pixel coordinate is x - 0.5)
bool has_point                # false: `point` is meaningless
geometry_msgs/Point point     # g, m, camera optical frame
float32 depth                 # m, the percentile depth d of the box's central region (z along the optical axis)
uint32 depth_pixels           # valid depth pixels that gave d
bool target_tracking          # the tracking mode in force
bool held                     # true: `point` was measured in an earlier image (HELD or LOCKED)
float32 point_age             # s since `point` was measured (0 when measured in this image)
bool hand_occluding           # the projected hand region overlaps the box's central region
float32 occluded_fraction     # fraction of the box's central region under the hand region, [0, 1]
float32 detector_ms           # detector time for this image (pre-process + inference + post-process)
