"""_physics."""
