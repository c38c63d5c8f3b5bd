"""MJX-ready robot models written by this project (LimX Oli, Unitree G1)."""
