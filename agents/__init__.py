"""Training and evaluation of stable-baselines3 agents on hydroarm (see README.md)."""
