"""The one exception type for bad user input.

Every problem with a file, a dataset or a parameter that the user can fix is raised
as :class:`InputError` with a one-line message naming the file (and video, frame and
box where they apply). The CLI prints the message and exits with status 2.
"""


class InputError(ValueError):
    """Bad user input: a missing or malformed file, an invalid value or option."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))
