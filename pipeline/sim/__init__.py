"""Simulation: the NICO-like robot, the tabletop scene, action primitives and the episode recorder.

pybullet is loaded by the modules that make a simulator (``pipeline.sim.bullet``), not by this package.
"""
