"""Exports: LUT files an engine loads, and the shader code that reads them."""
