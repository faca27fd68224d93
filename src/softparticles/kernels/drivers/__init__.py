"""What Python calls: the step loop, the batch engine, the trajectory kernel."""
