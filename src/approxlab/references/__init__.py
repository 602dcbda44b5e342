"""Ground truth to approximate: the GGX microfacet lobe, its samplers and its integrals."""
