# The E-optimality trade-off on three of the paper's cases: LCGP and prioritized A* planned at
# three bounds beta. A* ignores the bound, so its rows show how often the unconstrained plan
# falls below it (lc_violating_timesteps) at the same distance; LCGP's show what meeting it
# costs. Run it with `lcgp study beta-sweep --out results/beta-sweep`.
name: beta-sweep
description: LCGP and A* at three E-optimality bounds on paper cases 1-3
scenarios: [case1, case2, case3]    # bundled names, or YAML paths relative to this file
planners: [lcgp, astar]
settings:                           # each list is an axis of the grid
  e_bound: [0.1, 0.25, 0.5]         # replaces constraints.e_bound of every scenario
seeds: [0]                          # Monte Carlo seeds (a list, or a count N: 0 .. N-1)
trials: 10                          # Monte Carlo trials per grid point
