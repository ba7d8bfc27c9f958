name: nearest_neighbour
dual: true   # false: the nearest label's primal point only (near-optimum options)
