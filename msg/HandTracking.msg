# Result of the wrist tag bundle tracker (marker_tracker) for one image. Published for every
# processed image, whatever the outcome; `pose` is meaningful only when code == OK.
int8 OK=0                 # pose measured in this image
int8 NOT_SEEN=1           # no tag of the bundle in the image
int8 REJECTED=-1          # tags seen but no trustworthy pose (ambiguous, reprojection, depth; see message)
int8 INVALID_INPUT=-2     # malformed image or camera model

std_msgs/Header header          # stamp and frame_id of the image (the camera optical frame)
int8 code
string message                  # human-readable reason or summary
int32[] tag_ids                 # tags used for the pose
uint32 n_corners                # tag corners used (4 per tag)
float64 reprojection_error      # px, RMS over those corners (NaN when no pose was solved)
string flip_check               # how the planar ambiguity was settled: multi_tag, depth, prior, reprojection, unambiguous
float64 depth_correction        # m, range change from the depth image (0 when not applied)
float64 processing_time         # s, image in to result out inside the tracker
geometry_msgs/Pose pose         # hand_tool in header.frame_id, m (identity unless code == OK)
