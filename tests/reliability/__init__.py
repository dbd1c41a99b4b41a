"""Reliability tests (issue 9): bad input, injected faults, rollback, determinism, long runs."""
