name: knn
params:
  k: 1            # neighbours; k > 1 starts from the mean of their primal points
  start: primal   # primal (the run's IPOPT options) | near (near-optimum options) | primal_dual (the neighbour's multipliers too)
