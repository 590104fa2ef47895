import subprocess
import sys


def test_cli_help_lists_commands():
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "--help"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "Usage" in p.stdout


def test_unknown_character_is_one_line_error():
    from aomitsuba.character import load_character
    from aomitsuba.errors import AomitsubaError
    import pytest
    with pytest.raises(AomitsubaError, match="unknown character"):
        load_character("nobody")
