"""Kinodynamic planning for the PPS paper: QP steering and LQR-RRT exploration."""
