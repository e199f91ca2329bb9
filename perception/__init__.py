"""Dense-stereo obstacle estimation and pedestrian detection (pure numpy/OpenCV stages)."""
