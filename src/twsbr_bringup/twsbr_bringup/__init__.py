"""Launcher and shared rclpy helpers for the twsbr nodes."""
