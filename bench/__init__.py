"""Benchmarks that print tables: ``mowerd bench accuracy|speed|pedestrians``."""
