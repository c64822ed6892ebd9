"""Reference trajectory generator node for the two-wheeled self-balancing robot."""
