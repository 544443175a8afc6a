"""The one error type of the settings layer."""

class ConfigError(ValueError):
    """A preset, field or value that does not exist or is impossible; names it."""
