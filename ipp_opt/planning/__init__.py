"""Planning: the lattice, objectives, greedy viewpoint selection, path
evaluation, CMA-ES, the adaptive planner, the lawnmower baseline and missions."""
