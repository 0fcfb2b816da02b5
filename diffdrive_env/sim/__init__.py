"""Physics: world, robot (motors, traction), sensors (range, encoders) and scenes."""
