# The paper's load sampler (the default): each bus load, P and Q alike, times its own factor
# U(1 - variation, 1 + variation), around the network's nominal operating point.
name: uniform_per_bus
variation: null   # null: case_defaults (+-1 % for the 22- and 39-bus networks, +-0.5 % for the 118-bus)
