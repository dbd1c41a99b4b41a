"""flexarm: fmus package."""
