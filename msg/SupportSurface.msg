# The support surface (table top) in the scene map: the dominant near-horizontal plane of the
# depth points octomap_builder integrated since its last clear (mapping/support_surface.py), seen
# through the same (believed) camera transforms as the object point, so that a camera mount
# error moves both together. Plane: normal . p = offset, p in header.frame_id, m.
# Every message carries a status code and a human-readable message; the geometry below is valid
# only when code is SUCCESS. The codes are this message's own (mapping.support_surface's).
int8 SUCCESS=0
int8 NO_POINTS=-1        # too few depth points in the height range (nothing seen since the clear)
int8 NO_PLANE=-2         # points, but no near-horizontal plane with enough inliers (no table)
int8 NONE_BELOW=-3       # near-horizontal planes, but none under the query point
int8 INVALID_REQUEST=-4  # the query point is not finite, or its frame is unknown
std_msgs/Header header   # frame_id: the map frame (base_link); stamp: the last depth frame fed
int8 code
string message
geometry_msgs/Vector3 normal        # unit, pointing up (z > 0), in header.frame_id
float64 offset                      # m, normal . p = offset on the plane
float64 tilt                        # rad, angle between normal and the frame's z axis
geometry_msgs/Point centroid        # m, mean of the inliers, on the plane
float64 height                      # m, plane z under the centroid (the table's centre)
bool has_query                      # a query point was given (get_support_surface's `below`)
geometry_msgs/Point query           # m, that point in header.frame_id
float64 height_at_query             # m, plane z under the query point (0 without one)
# m, convex hull of the inliers (their xy hull lifted onto the plane), counter-clockwise seen
# from above
geometry_msgs/Point[] extent
float64 area                        # m^2, of that hull in xy
# m, the side of the inliers' minimum-area rectangle facing the robot (the table edge if it was
# in view, else where the view ended), right end (lower y) first
geometry_msgs/Point near_edge_start
geometry_msgs/Point near_edge_end
# m, frame x of the near edge's line at y = 0 (straight ahead of the robot) when the edge runs
# within 45 deg of the frame's y axis, else the x of its point nearest the z axis
float64 near_edge_x
uint32 inliers                      # points on the plane (one per voxel_size voxel; 1 cm: 100/dm^2)
float64 rms                         # m, residual of the least-squares fit
uint32 points                       # points in the estimator's cloud
uint32 frames                       # depth frames fed since the last clear
string optical_frame                # the camera optical frame of the last depth frame fed
geometry_msgs/Vector3 optical_normal  # the same plane in optical_frame, at that frame's camera pose
float64 optical_offset              # m
