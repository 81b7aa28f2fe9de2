"""Write a small rosbag2 MCAP with joint_states and end_effector_pose, as a robot would."""

from kdecomp_ros.core.se3 import pose_from_matrix
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores


def write_pose_bag(path, joint_names, q, T, frame_id: str, start_ns: int = 10 ** 18,
                   step_ns: int = 10_000_000) -> None:
    """One joint_states + end_effector_pose pair per row of q (N, n) / T (N, 4, 4)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    m = store.types
    positions, quats = pose_from_matrix(T)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                       typestore=store)
        poses = writer.add_connection('/end_effector_pose', 'geometry_msgs/msg/PoseStamped',
                                      typestore=store)
        for i, (qi, p, r) in enumerate(zip(q, positions, quats)):
            t = start_ns + i * step_ns
            stamp = m['builtin_interfaces/msg/Time'](sec=t // 10 ** 9, nanosec=t % 10 ** 9)
            header = m['std_msgs/msg/Header'](stamp=stamp, frame_id='')
            js = m['sensor_msgs/msg/JointState'](
                header=header, name=list(joint_names), position=qi.astype(float),
                velocity=qi[:0].astype(float), effort=qi[:0].astype(float))
            writer.write(joints, t, store.serialize_cdr(js, js.__msgtype__))
            pose = m['geometry_msgs/msg/Pose'](
                position=m['geometry_msgs/msg/Point'](x=p[0], y=p[1], z=p[2]),
                orientation=m['geometry_msgs/msg/Quaternion'](x=r[0], y=r[1], z=r[2], w=r[3]))
            ps = m['geometry_msgs/msg/PoseStamped'](
                header=m['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id), pose=pose)
            writer.write(poses, t, store.serialize_cdr(ps, ps.__msgtype__))
