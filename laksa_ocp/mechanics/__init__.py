"""Physics shared by every system: rotations, Lagrange equations by AD, aerodynamics,
wind and elastic lines."""
