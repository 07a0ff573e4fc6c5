"""Search over (roadmap node, timestep) for one robot at a time: LCGP and prioritized A*."""
