"""Adaptive state observer node for the two-wheeled self-balancing robot."""
