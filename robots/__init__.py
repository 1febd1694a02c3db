"""Manipulation: Pinocchio kinematics, a PyBullet tabletop scene, meshcat views."""
