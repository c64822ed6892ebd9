"""ros2_control adapter for twsbr: joint_states + Imu -> x, psi, delta; torques -> efforts."""
