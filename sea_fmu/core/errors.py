"""Exception hierarchy of sea-fmu.

Every exception the library raises on purpose derives from :class:`SeaFmuError`
and from the built-in it refines, so callers may catch either.
"""


class SeaFmuError(Exception):
    """Base class of every error raised by sea-fmu on purpose."""


class ParameterError(SeaFmuError, ValueError):
    """A parameter is out of its physical or numerical range.

    Attributes
    ----------
    field : str
        Name of the offending parameter.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


class DesignError(SeaFmuError, ValueError):
    """The controller synthesis cannot be carried out for the given plant or weights."""
