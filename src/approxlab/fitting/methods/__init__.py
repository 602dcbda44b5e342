"""Built-in optimization methods; importing this package registers them (see ``optimizers``)."""

from . import em, global_search, least_squares, local  # noqa: F401
