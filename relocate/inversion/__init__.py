"""Inverse models: normal form, classical and stable inversion, servo-constraints."""
