"""Exception tree of the typed client :class:`api.client.ControllerClient`.

::

    ControllerClientError                 base of everything the client raises
    ├── TransportError                    no HTTP answer (connection refused, reset, timeout), after retries
    ├── ResponseFormatError               an answer that is not the documented JSON
    └── ApiError                          an RFC 9457 problem answer (.status, .title, .detail, .issues)
        ├── AuthenticationError           401: missing, invalid, revoked or expired token
        ├── PermissionDeniedError         403: scope too small or token not bound to the feeder
        ├── NotFoundError                 404: unknown feeder, no plan yet, no prices
        ├── ConflictError                 409: older hour, conflicting repeat, feeder exists
        ├── PayloadTooLargeError          413: body over the service's limit
        ├── InvalidRequestError           422: bad fields, each with a JSON Pointer in .issues
        └── ServerError                   5xx
"""

from __future__ import annotations

from dataclasses import dataclass


class ControllerClientError(Exception):
    """Base class of every error raised by :mod:`api.client`."""


class TransportError(ControllerClientError):
    """The service could not be reached or did not answer (after the client's retries)."""


class ResponseFormatError(ControllerClientError):
    """The service answered with something that does not match the API schema."""


@dataclass(frozen=True)
class Issue:
    """One bad field of a request: JSON Pointer (``#/ewh_states/0/soc_kwh``) and message."""

    pointer: str
    detail: str


class ApiError(ControllerClientError):
    """The service refused the request with a problem document."""

    def __init__(
        self, status: int, title: str, detail: str | None = None, issues: list[Issue] | None = None
    ) -> None:
        self.status = status
        self.title = title
        self.detail = detail
        self.issues = list(issues or [])
        text = f"{status} {title}" + (f": {detail}" if detail else "")
        if self.issues:
            text += " [" + "; ".join(f"{i.pointer}: {i.detail}" for i in self.issues) + "]"
        super().__init__(text)


class AuthenticationError(ApiError):
    """401."""


class PermissionDeniedError(ApiError):
    """403."""


class NotFoundError(ApiError):
    """404."""


class ConflictError(ApiError):
    """409."""


class PayloadTooLargeError(ApiError):
    """413."""


class InvalidRequestError(ApiError):
    """422."""


class ServerError(ApiError):
    """5xx."""


BY_STATUS: dict[int, type[ApiError]] = {
    401: AuthenticationError,
    403: PermissionDeniedError,
    404: NotFoundError,
    409: ConflictError,
    413: PayloadTooLargeError,
    422: InvalidRequestError,
}
