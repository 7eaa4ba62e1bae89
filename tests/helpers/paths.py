"""Folders the tests read: the repository root (`REPO`, the checkout under test) and the committed binary
fixtures (`FIXTURES`, ``tests/fixtures``)."""

from __future__ import annotations

from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
REPO = TESTS.parent
FIXTURES = TESTS / "fixtures"
