"""benchmark_worker: the ROS side of one benchmark worker (see vs_grasping.bench.benchmark_worker).

`RosLink` is what the worker needs of ROS: whether its master is up, its node, and the simulator's
and the grasp stack's services, with replies turned into plain Python values and every failed
call into a `ServiceFailure`. Started by the runner (`benchmark_runner`), one process per worker:
  python -m vs_grasping.nodes.benchmark_worker --port 11711 --out DIR --name w0
"""
import sys
from contextlib import contextmanager

import rosgraph
import rospy

from vs_grasping.bench.benchmark_worker import (GroundTruth, ServiceFailure, parse_args,
                                                serve)
from vs_grasping.srv import GetGroundTruth, GraspObject, ResetSim, SpawnObject


@contextmanager
def _service_call():
    try:
        yield
    except (rospy.ServiceException, rospy.ROSException, OSError) as e:
        raise ServiceFailure(str(e)) from e


class RosLink:
    """The worker's master, node and service proxies (created by `init_node`)."""

    SERVICES = ("sim/reset", "sim/spawn_object", "sim/get_ground_truth", "/grasp_object")

    @staticmethod
    def master_online() -> bool:
        return rosgraph.is_master_online()

    def init_node(self, name):
        rospy.init_node(name, anonymous=False, disable_signals=True)
        self._reset = rospy.ServiceProxy("sim/reset", ResetSim)
        self._spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        self._grasp = rospy.ServiceProxy("/grasp_object", GraspObject)

    @staticmethod
    def wait_for_service(name, timeout) -> bool:
        try:
            rospy.wait_for_service(name, timeout=timeout)
            return True
        except rospy.ROSException:
            return False

    def reset(self, table_height=0.0, table_width=0.0, table_depth=0.0):
        """Arm to its resting pose, every object removed, the table rebuilt to this height and
        size (m; 0 = keep): (status code, message)."""
        with _service_call():
            r = self._reset(arm_pose="", arm_positions=[], remove_objects=True,
                            table_height=table_height, table_width=table_width,
                            table_depth=table_depth)
        return r.status.code, r.status.message

    def spawn(self, object_id, name, x, y, yaw):
        """A catalogue object at grid (x, y) m, yaw rad: (status code, message)."""
        with _service_call():
            r = self._spawn(object_id=object_id, name=name, x=x, y=y, yaw=yaw)
        return r.status.code, r.status.message

    @staticmethod
    def ground_truth_reader():
        """read(names) -> [GroundTruth] of the named objects (one call), through a proxy of its
        own (one per thread); a refused call gives one GroundTruth with its status."""
        proxy = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)

        def read(names):
            with _service_call():
                gt = proxy(names=list(names))
            if gt.status.code != 0:
                return [GroundTruth(gt.status.code, gt.status.message)]
            h = gt.hand_tool_pose.position
            out = []
            for pose in gt.object_poses:
                p, q = pose.position, pose.orientation
                out.append(GroundTruth(0, gt.status.message, gt.sim_time, (p.x, p.y, p.z),
                                       (q.x, q.y, q.z, q.w), (h.x, h.y, h.z)))
            return out
        return read

    def grasp(self, object_class) -> dict:
        """/grasp_object: the reply's fields by name."""
        with _service_call():
            r = self._grasp(object_class=object_class)
        return {field: getattr(r, field) for field in r.__slots__}


def main(argv=None):
    return serve(parse_args(argv), RosLink())


if __name__ == "__main__":
    sys.exit(main())
