"""A stand-in driver for tests/test_plant_node.py: answers every plant frame for
ANSWER_S seconds, then none for SILENT_S seconds, and prints how many frames arrived in each
phase. Single-threaded, so the count reflects the plant, not a slow test executor."""
import sys
import time

import rclpy

from vbs_interfaces.msg import PumpCommand, UnoTelemetry, ValveCommand
from vbs_sim import topics


def main():
    ns, answer_s, silent_s, timeout_s = sys.argv[1], *map(float, sys.argv[2:5])
    rclpy.init()
    node = rclpy.create_node("lockstep_peer")
    pump = node.create_publisher(PumpCommand, f"{ns}/{topics.PUMP_COMMAND}", 10)
    valves = node.create_publisher(ValveCommand, f"{ns}/{topics.VALVE_COMMAND}", 10)
    state = {"answer": True, "frames": 0}

    def on_frame(msg):
        state["frames"] += 1
        if state["answer"]:
            pump.publish(PumpCommand(header=msg.header))
            valves.publish(ValveCommand(header=msg.header))

    node.create_subscription(UnoTelemetry, f"{ns}/{topics.UNO_TELEMETRY}", on_frame, 10)

    def spin_for(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)

    # answers sent before our writers match the plant's readers would be lost
    while state["frames"] < 3 or pump.get_subscription_count() == 0 \
            or valves.get_subscription_count() == 0:
        spin_for(0.05)
    spin_for(timeout_s)
    n0 = state["frames"]
    spin_for(answer_s)
    answered = state["frames"] - n0
    state["answer"] = False
    spin_for(timeout_s)            # the frame in flight may still have been answered
    n1 = state["frames"]
    spin_for(silent_s)
    print(f"answered {answered} unanswered {state['frames'] - n1}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
