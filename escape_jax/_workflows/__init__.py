"""_workflows."""
