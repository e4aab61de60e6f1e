"""Loading system: confinement (lateral membranes, follower pressure), loading blocks with
absorbing layers, plates."""
