"""Shared rclpy plumbing of the twsbr nodes: parameters, QoS, executors, health, topics."""
