"""The daemon's own messages: JSON lines off a terminal (journald), readable text on one."""

import io
import json
from collections.abc import Iterator

import pytest
import structlog

from pioneer_bridge.daemon import configure_logging


@pytest.fixture(autouse=True)
def _restore_structlog() -> Iterator[None]:
    yield
    structlog.reset_defaults()


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_json_lines_when_not_a_terminal() -> None:
    out = io.StringIO()
    configure_logging(out)
    structlog.get_logger("t").warning("link lost", reason="end of stream")
    record = json.loads(out.getvalue().strip())
    assert record["event"] == "link lost"
    assert record["reason"] == "end of stream"
    assert record["level"] == "warning" and "timestamp" in record


def test_console_text_on_a_terminal() -> None:
    out = FakeTerminal()
    configure_logging(out)
    structlog.get_logger("t").info("connected", baud=9600)
    text = out.getvalue()
    assert "connected" in text and "baud=9600" in text
    assert not text.lstrip().startswith("{")
