"""The e2e run's bookkeeping (tests/e2e/run.py): named scenarios run in order, each check's line,
the warnings and failures, and a timing summary; exit 0 only if every check passed.

A scenario stops at its first failed check (:class:`Failure`). With E2E_KEEP_GOING=1 the checks
that allow it (:meth:`Checks.soft_fail`) are recorded and the scenario goes on, and after a
failed scenario the next ones run, but for those that need one that failed: to see every problem
in one run (still exit 1)."""

from __future__ import annotations

import sys
import time
import traceback
from dataclasses import dataclass, field
from typing import Callable


class Failure(Exception):
    """A check failed: its scenario stops here."""


def say(message: str) -> None:
    print(f"e2e: {message}", flush=True)


@dataclass
class Checks:
    """The lines, warnings and failures of the run, and which scenario is on."""

    keep_going: bool
    failures: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    scenario: str = ""

    def ok(self, message: str) -> None:
        say(f"ok: {message}")

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        say(f"warning: {message}")

    def soft_fail(self, message: str) -> None:
        """A failure that stops the scenario unless E2E_KEEP_GOING=1."""
        if not self.keep_going:
            raise Failure(message)
        self.failures.append(f"[{self.scenario}] {message}")
        print(f"e2e: FAIL (going on, E2E_KEEP_GOING=1): {message}", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class Scenario:
    name: str
    run: Callable[[], None]
    needs: tuple[str, ...] = ()  #: scenarios whose outputs it reads


def run_all(scenarios: list[Scenario], checks: Checks, outputs: str, logs: str) -> int:
    """Each scenario in turn (see the module's notes); the timing summary; the exit code."""
    started = time.monotonic()
    seconds: list[tuple[str, float]] = []
    failed: set[str] = set()
    for scenario in scenarios:
        missing = [name for name in scenario.needs if name in failed]
        if failed and not checks.keep_going:
            break
        if missing:
            failed.add(scenario.name)
            checks.failures.append(f"[{scenario.name}] not run: it needs {', '.join(missing)}")
            continue
        doc = (getattr(scenario.run, "func", scenario.run).__doc__ or "").strip().split("\n\n")[0]
        print(f"\n=== {scenario.name}" + (f": {' '.join(doc.split())}" if doc else ""), flush=True)
        checks.scenario = scenario.name
        begun, before = time.monotonic(), len(checks.failures)
        try:
            scenario.run()
        except Failure as failure:
            checks.failures.append(f"[{scenario.name}] {failure}")
        except Exception:  # noqa: BLE001 - the driver's own error: reported as the scenario's
            checks.failures.append(f"[{scenario.name}] the driver failed:\n{traceback.format_exc()}")
        if len(checks.failures) > before:
            failed.add(scenario.name)
        seconds.append((scenario.name, time.monotonic() - begun))
    print("\n=== timing summary")
    for name, spent in seconds:
        print(f"  {spent:6.1f} s  {name}")
    print(f"  {time.monotonic() - started:6.1f} s  total")
    for warning in checks.warnings:
        say(f"warning: {warning}")
    if checks.failures:
        print()
        for failure in checks.failures:
            print(f"e2e: FAIL: {failure}", file=sys.stderr)
        print(f"e2e: FAILED (exit 1); logs in {logs}", file=sys.stderr)
        return 1
    say(f"PASSED: all checks (outputs in {outputs})")
    return 0
