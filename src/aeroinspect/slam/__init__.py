"""Visual odometry (SPEC §3): keyframe-based stereo tracking on ORB features."""
