"""flexarm: harness package."""
