"""The plugin's Hydra configs (``method/knn.yaml``), on acopfbench's search path."""
