"""The MuJoCo-free core: parameters, the force law, references, metrics, sensing and the rig profile.

Nothing here imports mujoco or dm_control; the controllers build on this layer only.
"""
