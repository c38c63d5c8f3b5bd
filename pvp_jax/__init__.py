"""pvp_jax: JAX/MJX training of humanoid whole-body control with state representation
learning."""

__version__ = "0.1.0"
