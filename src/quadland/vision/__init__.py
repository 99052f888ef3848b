"""Perception: landmark detection and pose, AprilTag, optical flow."""
