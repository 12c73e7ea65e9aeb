"""Training pieces shared by the recipes: builders, checkpoints, greedy evaluation."""
