"""Training pieces shared by the recipes: builders, the RNG states of a resume, greedy evaluation, the gradient step; the policy file is vertinav.policy."""
