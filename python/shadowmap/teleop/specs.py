"""The error for a malformed ``--source`` / ``--sink`` spec: a usage error, not a failure."""


class SpecError(ValueError):
    """A source or sink spec that does not parse (the CLI exits 2 on it)."""
