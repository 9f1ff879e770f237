"""Evaluation: in-process episodes and the paper's score from starts in rooms and in corridors."""
