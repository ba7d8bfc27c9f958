"""The Hydra configs of acopfbench, shipped in the wheel as the package ``acopfbench.conf``."""
