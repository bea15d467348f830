"""Long jobs that resume: the checkpoint runner, sweeps, comparisons, tuning and the paper's reproduction."""
