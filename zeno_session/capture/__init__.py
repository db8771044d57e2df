"""Skeleton sources (SPEC §2): recorded Kinect files, generic skeleton CSV, video and cameras."""
