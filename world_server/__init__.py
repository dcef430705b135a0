"""The world server: ground truth, motion, sensing and the tick loop (`python -m world_server`)."""
