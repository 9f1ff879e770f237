"""Training: rewards, segmentation pre-training, advantage actor-critic, checkpoints."""
