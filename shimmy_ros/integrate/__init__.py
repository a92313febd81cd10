"""Fixed-step integrators and run loops shared by all models."""
