"""PyBullet stand-in for Spot with soft cloth and the paper's three tasks."""
