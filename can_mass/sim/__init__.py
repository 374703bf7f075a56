"""The vehicle simulator: pure numerics, no bus, no clock, no files."""
