"""Bringup of the twsbr graph: the launcher (twsbr-launch) and the reset CLI (twsbr-reset)."""
