"""The package's own error base class, for failures that are not bad arguments."""


class CoopFDIError(Exception):
    """Base class of coopfdi's own errors (bad arguments are ValueError or TypeError)."""
