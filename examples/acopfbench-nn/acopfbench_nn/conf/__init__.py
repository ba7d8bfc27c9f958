"""The plugin's Hydra configs (``method/nearest_neighbour.yaml``), on acopfbench's search path."""
