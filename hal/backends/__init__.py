"""Robot backends: sim (sim2d), and later mbot (serial) and replay (logs)."""
