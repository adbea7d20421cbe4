"""The closed loop: plant blocks, real-time guard, the loop itself, its summary, invariants and files."""
