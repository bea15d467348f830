"""The simulator: the MJCF model, the force hook, the plant, the closed-loop engine, rollouts and batches."""
