twsbr_launch:
  ros__parameters: {}
