"""The twsbr robot in MuJoCo (headless) behind a ros2_control-like interface, and its graph."""
