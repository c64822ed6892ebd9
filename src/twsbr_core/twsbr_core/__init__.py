"""twsbr core: ROS-free algorithms of the two-wheeled self-balancing robot (no rclpy here)."""

__version__ = "0.1.0"
