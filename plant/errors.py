"""Exceptions raised by plant/: bad descriptions and failed integrations."""


class DescriptionError(ValueError):
    """A robot description or parameter value is invalid; the message names the field."""


class IntegrationError(RuntimeError):
    """A fixed-step integration failed (non-finite state, Newton did not converge)."""
