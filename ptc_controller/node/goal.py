"""``ptc goal X Y Z QW QX QY QZ``: publish one goal PoseStamped and exit once delivered."""
import argparse
import sys
import time

from geometry_msgs.msg import PoseStamped
from rclpy.duration import Duration

from ptc_msgs_py.conversions import fill_pose
from ptc_msgs_py.rosnode import ros_context
from ptc_msgs_py.topics import GOAL, qos


def parse_args(argv):
    ap = argparse.ArgumentParser(
        prog='ptc goal', description='Publish one end-effector goal on /goal_pose and exit 0 '
        'once a subscriber acknowledged it (reliable QoS); non-zero after --timeout.')
    for name in ('x', 'y', 'z'):
        ap.add_argument(name, type=float, help=f'goal position {name} [m] in frame world')
    for name in ('qw', 'qx', 'qy', 'qz'):
        ap.add_argument(name, type=float, help=f'goal orientation quaternion {name} (scalar first)')
    ap.add_argument('--frame', default='world', help='header.frame_id (default world)')
    ap.add_argument('--topic', default='/goal_pose')
    ap.add_argument('--timeout', type=float, default=10.0,
                    help='seconds to wait for a subscriber and its acknowledgement')
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    with ros_context('ptc_goal') as node:
        pub = node.create_publisher(PoseStamped, args.topic, qos(GOAL))
        deadline = time.monotonic() + args.timeout
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                print(f'ptc goal: no subscriber on {args.topic} after {args.timeout:.1f} s '
                      '(is the controller running, on this ROS_DOMAIN_ID?)', file=sys.stderr)
                return 1
            time.sleep(0.02)
        msg = fill_pose(PoseStamped(), 0.0, (args.x, args.y, args.z),
                        (args.qw, args.qx, args.qy, args.qz), frame=args.frame)
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)
        remaining = max(deadline - time.monotonic(), 0.1)
        if not pub.wait_for_all_acked(Duration(seconds=remaining)):
            print(f'ptc goal: goal published but not acknowledged within {args.timeout:.1f} s',
                  file=sys.stderr)
            return 1
    print(f'ptc goal: delivered p=({args.x}, {args.y}, {args.z}) '
          f'Q=({args.qw}, {args.qx}, {args.qy}, {args.qz}) frame {args.frame!r}')
    return 0
