"""One exception root for everything hybridiag raises on purpose."""


class HybridiagError(Exception):
    """Root of hybridiag's errors; the CLI prints its message on one line and exits non-zero."""


class ParameterError(HybridiagError):
    """The parameter source is missing a value, or a value is malformed."""


class InputError(HybridiagError):
    """Bad user input: an unknown name, a malformed file, an impossible option value."""


class OutputError(HybridiagError):
    """An output could not be written (a full disk, an I/O error); nothing partial is left."""
