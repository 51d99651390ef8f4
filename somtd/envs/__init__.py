"""Environments: the batched gridworld (``somtd.envs.gridworld``) and its gymnasium wrappers.

Importing this package registers ``somtd/GridWorld-v0`` with gymnasium (idempotent).
"""

from somtd.envs.registration import register_envs

register_envs()
