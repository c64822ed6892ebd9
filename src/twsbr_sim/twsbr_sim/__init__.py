"""Two-wheeled self-balancing robot plant simulator node."""
