"""The plant node's ``inject_fault`` service (vbs_interfaces/srv/InjectFault): the ROS side
of vbs_sim.faults. The service's ``KIND_<NAME>`` constants are the one numbering; the names
are vbs_sim.faults'. A real vehicle has no such service.

    FaultInjection(node, plant_faults)   # creates the service; log_events() each frame
"""
from __future__ import annotations

from rclpy.node import Node

from vbs_interfaces.srv import InjectFault
from vbs_sim import faults as fault_kinds
from vbs_sim.faults import Fault, PlantFaults
from vbs_sim.parameters import ParameterError

SERVICE = "inject_fault"
# number -> name, from the service definition itself
KIND_NAMES: dict[int, str] = {getattr(InjectFault.Request, f"KIND_{name.upper()}"): name
                              for name in fault_kinds.KINDS}


class FaultInjection:
    """The service on ``node``, feeding ``plant_faults``; events go to the node's log."""

    def __init__(self, node: Node, plant_faults: PlantFaults):
        self.node = node
        self.faults = plant_faults
        self.service = node.create_service(InjectFault, SERVICE, self.on_request)
        for item in plant_faults.scheduled:
            node.get_logger().info(f"fault scheduled: {item.fault.describe()} "
                                   f"{item.trigger.describe()}")

    def on_request(self, request: InjectFault.Request, response: InjectFault.Response):
        name = KIND_NAMES.get(request.kind)
        if name is None:
            response.success = False
            response.message = (f"kind {request.kind}: unknown; allowed "
                                f"{', '.join(f'{k} {n}' for k, n in sorted(KIND_NAMES.items()))}")
            return response
        try:
            fault = Fault(name, request.value, request.duration_s)
        except ParameterError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success = True
        response.message = self.faults.inject(fault)
        self.node.get_logger().warning(f"inject_fault: {response.message}")
        return response

    def log_events(self) -> None:
        for t_s, text in self.faults.drain_events():
            self.node.get_logger().warning(f"t = {t_s:.2f} s: {text}")
