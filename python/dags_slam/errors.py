"""Exceptions raised for bad user input; the CLI prints them without a traceback."""


class DagsError(Exception):
    """Base class of errors a user can act on (bad file, bad value, missing model)."""


class DatasetError(DagsError, ValueError):
    """A dataset file is missing, unreadable or malformed; the message names file and line."""


class ModelError(DagsError, ValueError):
    """A model file is missing or does not have the expected layout."""
