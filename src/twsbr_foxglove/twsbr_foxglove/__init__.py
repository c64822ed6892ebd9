"""Live view of the twsbr graph: Foxglove WebSocket bridge and RViz markers (``twsbr-foxglove``)."""
