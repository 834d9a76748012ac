"""3DArm: inertial upper-limb motion tracking."""

__version__ = "0.1.0"
