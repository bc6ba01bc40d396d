"""highway."""
