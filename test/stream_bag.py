"""Write a bag as a real robot records it: two streams on their own rates and stamps."""

from kdecomp_ros.core.se3 import pose_from_matrix
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores


def write_stream_bag(path, joint_names, joint_ns, q, pose_ns, T, frame_id='world',
                     joints_topic='/joint_states', poses_topic='/end_effector_pose'):
    """joint_states (names as given, stamps joint_ns) and poses (stamps pose_ns), MCAP."""
    store = get_typestore(Stores.ROS2_JAZZY)
    m = store.types
    positions, quats = pose_from_matrix(T)

    def header(t, frame=''):
        t = int(t)
        stamp = m['builtin_interfaces/msg/Time'](sec=t // 10 ** 9, nanosec=t % 10 ** 9)
        return m['std_msgs/msg/Header'](stamp=stamp, frame_id=frame)

    events = sorted([(int(t), 0, i) for i, t in enumerate(joint_ns)]
                    + [(int(t), 1, i) for i, t in enumerate(pose_ns)])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection(joints_topic, 'sensor_msgs/msg/JointState',
                                       typestore=store)
        poses = writer.add_connection(poses_topic, 'geometry_msgs/msg/PoseStamped',
                                      typestore=store)
        for t, stream, i in events:
            if stream == 0:
                msg = m['sensor_msgs/msg/JointState'](
                    header=header(t), name=list(joint_names),
                    position=np.asarray(q[i], dtype=float), velocity=np.zeros(0),
                    effort=np.zeros(0))
                writer.write(joints, t, store.serialize_cdr(msg, msg.__msgtype__))
                continue
            p, r = positions[i], quats[i]
            pose = m['geometry_msgs/msg/Pose'](
                position=m['geometry_msgs/msg/Point'](x=p[0], y=p[1], z=p[2]),
                orientation=m['geometry_msgs/msg/Quaternion'](x=r[0], y=r[1], z=r[2], w=r[3]))
            msg = m['geometry_msgs/msg/PoseStamped'](header=header(t, frame_id), pose=pose)
            writer.write(poses, t, store.serialize_cdr(msg, msg.__msgtype__))
