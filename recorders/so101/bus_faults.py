"""What a failed Feetech bus transaction is: the error classes a caller catches, and the bus's counters.

:class:`BusError` names where and why (port, servo id, register, SDK result code, error bits, attempts)
and pickles across processes; :class:`BusTimeoutError` (no reply), :class:`BusCorruptError` (a malformed
or implausible reply) and :class:`ServoErrorBits` (fatal error bits in the status byte) say which.
:class:`BusStats` counts transactions, retries and faults by kind. Nothing here needs the SDK, so code
that only reports bus faults (calibration, the session's bus monitor) imports this module alone.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from .protocol import CommResult

__all__ = ["BusError", "BusTimeoutError", "BusCorruptError", "ServoErrorBits", "BusStats"]


class BusError(RuntimeError):
    """A bus transaction failed. Attributes name where and why."""

    def __init__(
        self,
        problem: str,
        *,
        port: str,
        servo_id: int | None = None,
        register: str | None = None,
        code: int | None = None,
        error_bits: int = 0,
        attempts: int = 1,
    ) -> None:
        self.problem = problem
        self.port = port
        self.servo_id = servo_id
        self.register = register
        self.code = code
        self.error_bits = error_bits
        self.attempts = attempts
        where = [f"port {port}"]
        if servo_id is not None:
            where.append(f"servo id {servo_id}")
        if register is not None:
            where.append(f"register {register}")
        msg = f"{', '.join(where)}: {problem}"
        if code is not None:
            msg += f" [{CommResult.describe(code)}]"
        if attempts > 1:
            msg += f" after {attempts} attempts"
        super().__init__(msg)

    def _fields(self) -> dict:
        return dict(port=self.port, servo_id=self.servo_id, register=self.register,
                    code=self.code, error_bits=self.error_bits, attempts=self.attempts)

    def __reduce__(self):
        # Keyword-only fields: the default pickling (args only) cannot rebuild
        # us, which breaks passing errors between processes.
        return _rebuild_error, (type(self), self.problem, self._fields())

    def after_attempts(self, attempts: int) -> "BusError":
        """The same error, re-worded to say how many attempts were made."""
        cls = BusCorruptError if isinstance(self, _Stale) else type(self)
        return cls(self.problem, **{**self._fields(), "attempts": attempts})


def _rebuild_error(cls, problem, fields):
    return cls(problem, **fields)


class BusTimeoutError(BusError):
    """No (complete) reply within the timeout: servo unpowered, unplugged, wrong id or baud."""


class BusCorruptError(BusError):
    """A reply arrived but was malformed: bad checksum, truncated, wrong shape or implausible."""


class ServoErrorBits(BusError):
    """The servo answered with fatal error bits set in its status byte."""


class _Stale(BusCorruptError):
    """A well-formed reply that does not answer this request (a leftover)."""


_FAULT_KIND = {BusTimeoutError: "timeout", BusCorruptError: "corrupt", _Stale: "stale", ServoErrorBits: "error_bits"}


@dataclass
class BusStats:
    """Counters since the bus was created.

    ``transactions`` counts logical operations (one ``sync_read`` is one),
    ``attempts`` every packet exchange, ``retries`` the repeated ones,
    ``failures`` operations that raised.  ``faults`` counts failed attempts by
    kind: timeout, corrupt, stale, error_bits, port_busy, tx_fail.
    ``warnings`` counts non-fatal error bits by name.  ``discarded_bytes``
    are leftovers thrown away while resyncing after a failure (evidence of
    late replies); ``resyncs`` counts those resync exchanges.
    """

    transactions: int = 0
    attempts: int = 0
    retries: int = 0
    failures: int = 0
    resyncs: int = 0
    discarded_bytes: int = 0
    faults: Counter = field(default_factory=Counter)
    warnings: Counter = field(default_factory=Counter)

    def as_dict(self) -> dict:
        return {
            "transactions": self.transactions,
            "attempts": self.attempts,
            "retries": self.retries,
            "failures": self.failures,
            "resyncs": self.resyncs,
            "discarded_bytes": self.discarded_bytes,
            "faults": dict(self.faults),
            "warnings": dict(self.warnings),
        }
