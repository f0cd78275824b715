"""ROS 2 nodes: thin rclpy adapters over the plain-Python modules of this package."""
