"""Backends of the driver: where actuator commands go and raw telemetry comes from."""
from vbs_drivers.backends.base import Backend, LinkHealth

__all__ = ["Backend", "LinkHealth"]
