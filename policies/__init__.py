"""Policies learned from the planner's demonstrations (behaviour cloning, DAgger, RL fine-tuning): to come."""
