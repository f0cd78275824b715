"""A minimal rclpy lifecycle node for the launcher's lifecycle tests (a stand-in for the
managed driver): it prints each transition, publishes ``<ns>/heartbeat`` only while
active, and with ``--refuse-activate`` fails its activate transition."""
import argparse
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from std_msgs.msg import String


class Peer(LifecycleNode):
    def __init__(self, refuse_activate: bool):
        super().__init__("lifecycle_peer")
        self.refuse_activate = refuse_activate
        self.pub = self.create_lifecycle_publisher(String, "heartbeat", 10)
        self.create_timer(0.1, lambda: self.pub.publish(String(data="alive")))
        print("peer unconfigured", flush=True)

    def on_configure(self, state):
        print("peer configured", flush=True)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        if self.refuse_activate:
            print("peer refuses to activate", flush=True)
            return TransitionCallbackReturn.FAILURE
        print("peer activated", flush=True)
        return super().on_activate(state)

    def on_deactivate(self, state):
        print("peer deactivated", flush=True)
        return super().on_deactivate(state)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--refuse-activate", action="store_true")
    args, _ = ap.parse_known_args(rclpy.utilities.remove_ros_args(sys.argv)[1:])
    rclpy.init()
    node = Peer(args.refuse_activate)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
