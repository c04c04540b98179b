"""Exceptions of the ``shields`` package (one small tree, as ``qpsolvers.exceptions``)."""


class ShieldError(Exception):
    """Base class of every error the shields raise."""


class ShieldConfigError(ShieldError, ValueError):
    """Shield parameters that cannot keep their promise (e.g. fail the Section IV-B condition)."""


class ShieldInputError(ShieldError, ValueError):
    """Bad input at the shield's boundary: wrong shape, NaN/inf, or an env without a controller view."""
