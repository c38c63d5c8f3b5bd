"""Experiment configs (`python -m pvp_jax.train --config experiments/<name>.py`)."""
