"""MuJoCo off-screen rendering with an exact pinhole camera, shared by the generator and the VSD metric.

Import :func:`poserender.backend.select_backend` (or any module here) before ``mujoco``: the GL backend must be
chosen through ``MUJOCO_GL`` before MuJoCo loads.
"""
