"""flexarm: plant package."""
