"""Sliding-mode controller node for the two-wheeled self-balancing robot."""
