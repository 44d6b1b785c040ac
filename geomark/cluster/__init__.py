"""Clustering of projected body points: the 1-D SOM of maier2011 and baselines."""

from .som import SOM1D, node_count_sweep, quantization_error, som_1d, topographic_error

__all__ = ["SOM1D", "node_count_sweep", "quantization_error", "som_1d", "topographic_error"]
