"""flexarm: controllers package."""
