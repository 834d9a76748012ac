"""3DArm."""
