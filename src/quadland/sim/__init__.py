"""The simulator: vehicle dynamics, sensors, rendered camera, scenarios."""
