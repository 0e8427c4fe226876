#!/usr/bin/env python3
"""An outside CDR codec for ProAct's ROS 2 tests (PyPI `rosbags`).

  ros2_rosbags.py golden           print `name hex` for fixed messages
  ros2_rosbags.py decode TYPE FILE  decode FILE as TYPE, print it as JSON
  ros2_rosbags.py bag OUT_DIR FRAMES_DIR
                                    write a rosbag2 bag (MCAP storage) of the
                                    camera topics from raw frames (meta.json)
"""
import json
import sys

import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

ts = get_typestore(Stores.ROS2_JAZZY)
EXTRA = {
    'control_msgs/msg/JointTolerance': 'string name\nfloat64 position\nfloat64 velocity\nfloat64 acceleration\n',
    'control_msgs/msg/JointComponentTolerance': 'string joint_name\nuint16 component\nfloat64 position\nfloat64 velocity\nfloat64 acceleration\n',
    'control_msgs/msg/FollowJointTrajectory_Goal': (
        'trajectory_msgs/JointTrajectory trajectory\n'
        'trajectory_msgs/MultiDOFJointTrajectory multi_dof_trajectory\n'
        'control_msgs/JointTolerance[] path_tolerance\n'
        'control_msgs/JointComponentTolerance[] component_path_tolerance\n'
        'control_msgs/JointTolerance[] goal_tolerance\n'
        'control_msgs/JointComponentTolerance[] component_goal_tolerance\n'
        'builtin_interfaces/Duration goal_time_tolerance\n'),
    'control_msgs/msg/FollowJointTrajectory_SendGoal_Request': (
        'unique_identifier_msgs/UUID goal_id\ncontrol_msgs/FollowJointTrajectory_Goal goal\n'),
    'franka_msgs/msg/GraspEpsilon': 'float64 inner\nfloat64 outer\n',
    'franka_msgs/msg/Grasp_Goal': 'float64 width\nfranka_msgs/GraspEpsilon epsilon\nfloat64 speed\nfloat64 force\n',
}
for name, text in EXTRA.items():
    ts.register(get_types_from_msg(text, name))
T = ts.types


def time(s, ns):
    return T['builtin_interfaces/msg/Time'](sec=s, nanosec=ns)


def header(s, ns, frame):
    return T['std_msgs/msg/Header'](stamp=time(s, ns), frame_id=frame)


def f64(*v):
    return np.array(v, dtype=np.float64)


def point(pos, vel, sec, nsec):
    return T['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=f64(*pos), velocities=f64(*vel), accelerations=f64(), effort=f64(),
        time_from_start=T['builtin_interfaces/msg/Duration'](sec=sec, nanosec=nsec))


def goldens():
    g = {}
    g['sensor_msgs/msg/JointState'] = T['sensor_msgs/msg/JointState'](
        header=header(12, 345, 'base'), name=['fr3_joint1', 'j2'],
        position=f64(0.5, -1.25), velocity=f64(0.0, 0.0), effort=f64())
    g['sensor_msgs/msg/Image'] = T['sensor_msgs/msg/Image'](
        header=header(1, 2, 'cam'), height=1, width=2, encoding='rgb8', is_bigendian=0, step=6,
        data=np.array([1, 2, 3, 4, 5, 6], dtype=np.uint8))
    g['sensor_msgs/msg/CameraInfo'] = T['sensor_msgs/msg/CameraInfo'](
        header=header(3, 4, 'camera_color_optical_frame'), height=480, width=640,
        distortion_model='plumb_bob', d=f64(0.1, 0.0, 0.0, 0.0, 0.0),
        k=f64(615, 0, 320, 0, 615, 240, 0, 0, 1), r=f64(1, 0, 0, 0, 1, 0, 0, 0, 1),
        p=f64(615, 0, 320, 0, 0, 615, 240, 0, 0, 0, 1, 0), binning_x=0, binning_y=0,
        roi=T['sensor_msgs/msg/RegionOfInterest'](x_offset=1, y_offset=2, height=3, width=4, do_rectify=True))
    V = T['geometry_msgs/msg/Vector3']
    Q = T['geometry_msgs/msg/Quaternion']
    g['tf2_msgs/msg/TFMessage'] = T['tf2_msgs/msg/TFMessage'](transforms=[
        T['geometry_msgs/msg/TransformStamped'](
            header=header(5, 6, 'fr3_link0'), child_frame_id='camera_link',
            transform=T['geometry_msgs/msg/Transform'](
                translation=V(x=1.2, y=0.0, z=0.95), rotation=Q(x=0.0, y=0.5, z=0.0, w=0.8660254)))])
    uuid = T['unique_identifier_msgs/msg/UUID'](uuid=np.arange(16, dtype=np.uint8))
    g['action_msgs/msg/GoalStatusArray'] = T['action_msgs/msg/GoalStatusArray'](status_list=[
        T['action_msgs/msg/GoalStatus'](goal_info=T['action_msgs/msg/GoalInfo'](goal_id=uuid, stamp=time(7, 8)), status=4)])
    traj = T['trajectory_msgs/msg/JointTrajectory'](
        header=header(0, 0, ''), joint_names=['fr3_joint1', 'fr3_joint2'],
        points=[point([0.0, 0.1], [0.0, 0.0], 0, 0), point([0.2, 0.3], [0.0, 0.0], 1, 500000000)])
    mdof = T['trajectory_msgs/msg/MultiDOFJointTrajectory'](header=header(0, 0, ''), joint_names=[], points=[])
    dur = T['builtin_interfaces/msg/Duration']
    goal = T['control_msgs/msg/FollowJointTrajectory_Goal'](
        trajectory=traj, multi_dof_trajectory=mdof,
        path_tolerance=[], component_path_tolerance=[],
        goal_tolerance=[T['control_msgs/msg/JointTolerance'](name='fr3_joint1', position=0.01, velocity=0.0, acceleration=0.0)],
        component_goal_tolerance=[], goal_time_tolerance=dur(sec=0, nanosec=250000000))
    g['control_msgs/msg/FollowJointTrajectory_SendGoal_Request'] = T[
        'control_msgs/msg/FollowJointTrajectory_SendGoal_Request'](goal_id=uuid, goal=goal)
    g['franka_msgs/msg/Grasp_Goal'] = T['franka_msgs/msg/Grasp_Goal'](
        width=0.04, epsilon=T['franka_msgs/msg/GraspEpsilon'](inner=0.035, outer=0.04), speed=0.1, force=20.0)
    return g


def plain(m):
    if isinstance(m, np.ndarray):
        return m.tolist()
    if isinstance(m, (list, tuple)):
        return [plain(x) for x in m]
    if hasattr(m, '__dataclass_fields__'):
        return {k: plain(getattr(m, k)) for k in m.__dataclass_fields__ if k != '__msgtype__'}
    return m


def bag(out, frames_dir):
    """A rosbag2 bag with MCAP storage, as `ros2 bag record -s mcap` writes
    it: colour (bgr8, to exercise the conversion), aligned depth (16UC1 mm),
    CameraInfo, /tf_static once, and the simulator's instance buffer
    (32SC1) with its labels, from the raw frames listed in meta.json."""
    import os
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import StoragePlugin

    with open(os.path.join(frames_dir, 'meta.json')) as f:
        meta = json.load(f)
    w, h = meta['width'], meta['height']
    fx, fy, cx, cy = meta['fx'], meta['fy'], meta['cx'], meta['cy']
    frame_id = 'camera_color_optical_frame'
    Image = T['sensor_msgs/msg/Image']
    raw = lambda name, dtype: np.fromfile(os.path.join(frames_dir, name), dtype=dtype)
    t0 = 1_700_000_000 * 10**9
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for topic, msgtype in [
            ('/camera/camera/color/image_raw', 'sensor_msgs/msg/Image'),
            ('/camera/camera/aligned_depth_to_color/image_raw', 'sensor_msgs/msg/Image'),
            ('/camera/camera/color/camera_info', 'sensor_msgs/msg/CameraInfo'),
            ('/tf_static', 'tf2_msgs/msg/TFMessage'),
            ('/proact_sim/instance', 'sensor_msgs/msg/Image'),
            ('/proact_sim/instance/labels', 'std_msgs/msg/String'),
            ('/rosout_unrelated', 'std_msgs/msg/String'),
        ]:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)

        def put(topic, msg, ns):
            writer.write(conns[topic], ns, ts.serialize_cdr(msg, msg.__msgtype__))

        p, q = meta['pose']['p'], meta['pose']['q']
        tf = T['tf2_msgs/msg/TFMessage'](transforms=[T['geometry_msgs/msg/TransformStamped'](
            header=header(t0 // 10**9, 0, meta['base_frame']),
            child_frame_id=frame_id,
            transform=T['geometry_msgs/msg/Transform'](
                translation=T['geometry_msgs/msg/Vector3'](x=p[0], y=p[1], z=p[2]),
                rotation=T['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3])))])
        put('/tf_static', tf, t0)
        put('/rosout_unrelated', T['std_msgs/msg/String'](data='not a camera topic'), t0)
        for k, fr in enumerate(meta['frames']):
            ns = t0 + int(round(fr['t'] * 1e9))
            hd = header(ns // 10**9, ns % 10**9, frame_id)
            rgb = raw(fr['rgb'], np.uint8).reshape(h, w, 3)
            bgr = np.ascontiguousarray(rgb[:, :, ::-1]).reshape(-1)
            put('/camera/camera/color/image_raw', Image(
                header=hd, height=h, width=w, encoding='bgr8', is_bigendian=0,
                step=w * 3, data=bgr), ns)
            depth_mm = np.round(raw(fr['depth'], '<f4') * 1000.0).astype('<u2')
            put('/camera/camera/aligned_depth_to_color/image_raw', Image(
                header=hd, height=h, width=w, encoding='16UC1', is_bigendian=0,
                step=w * 2, data=depth_mm.view(np.uint8)), ns + 1000)
            put('/camera/camera/color/camera_info', T['sensor_msgs/msg/CameraInfo'](
                header=hd, height=h, width=w, distortion_model='plumb_bob',
                d=f64(0, 0, 0, 0, 0),
                k=f64(fx, 0, cx, 0, fy, cy, 0, 0, 1),
                r=f64(1, 0, 0, 0, 1, 0, 0, 0, 1),
                p=f64(fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0),
                binning_x=0, binning_y=0,
                roi=T['sensor_msgs/msg/RegionOfInterest'](
                    x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)), ns + 2000)
            inst = raw(fr['instance'], '<u4').astype('<i4')
            put('/proact_sim/instance/labels', T['std_msgs/msg/String'](data=json.dumps(
                {'object_base': meta['object_base'], 'labels': fr['labels']})), ns + 3000)
            put('/proact_sim/instance', Image(
                header=hd, height=h, width=w, encoding='32SC1', is_bigendian=0,
                step=w * 4, data=inst.view(np.uint8)), ns + 4000)


def main():
    cmd = sys.argv[1]
    if cmd == 'bag':
        bag(sys.argv[2], sys.argv[3])
        return
    if cmd == 'golden':
        for name, m in goldens().items():
            print(name, ts.serialize_cdr(m, name).hex())
    elif cmd == 'decode':
        name, path = sys.argv[2], sys.argv[3]
        with open(path, 'rb') as f:
            m = ts.deserialize_cdr(f.read(), name)
        print(json.dumps(plain(m)))
    else:
        raise SystemExit(f'unknown command {cmd}')


if __name__ == '__main__':
    main()
