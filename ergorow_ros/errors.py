"""Exception hierarchy: every error this package raises derives from :class:`ErgorowError`."""


class ErgorowError(Exception):
    """Root of all ergorow_ros errors."""


class ParameterError(ErgorowError, ValueError):
    """A model, estimator or node parameter is invalid; the message names the field."""

    def __init__(self, field: str, value: object, requirement: str) -> None:
        self.field = field
        self.value = value
        super().__init__(f'{field} {requirement}, got {value!r}')


class ShapeError(ErgorowError, ValueError):
    """An array argument has the wrong shape; the message gives expected and actual shapes."""

    def __init__(self, name: str, expected: str, actual: tuple[int, ...]) -> None:
        self.name = name
        super().__init__(f'{name} must have shape {expected}, got {actual!r}')


class BagError(ErgorowError):
    """A bag cannot be read or written; the message names the file and the reason."""

    def __init__(self, path: object, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f'{path}: {reason}')


class OutputError(ErgorowError):
    """An output path cannot be written: the message names the path and the reason."""

    def __init__(self, path: object, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f'cannot write {path}: {reason}')


class C3DError(ErgorowError):
    """A C3D file cannot be imported; the message names the file and what is wrong."""

    def __init__(self, path: object, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f'{path}: {reason}')


class StampError(ErgorowError, ValueError):
    """A header stamp is not a valid time (a nanosec field of 1e9 or more).

    ``reason`` is the reason code a diagnostics counter can file it under.
    """

    reason = 'invalid_stamp'

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec = sec
        self.nanosec = nanosec
        super().__init__(f'header stamp nanosec must be in [0, 1000000000), got '
                         f'sec={sec}, nanosec={nanosec}')
