"""Imports every task module so that each registers its tasks."""
