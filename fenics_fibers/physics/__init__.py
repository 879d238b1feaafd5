"""Beam physics: material and sections, kinematics of each model, energy density, the beam system in UFL."""
