"""The plant: pure numerics over flat arrays (Fossen 6-DOF rigid body, pectoral fins, RK4 over a fin cycle)."""
