"""GTR2L Driving Lab: game-theoretic risk-shaped RL for safe autonomous driving (research library)."""

__version__ = "0.1.0"
