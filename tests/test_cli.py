import subprocess
import sys

from aomitsuba.cli import main

COMMANDS = ("version", "pose", "preview", "bake", "render", "fit", "evaluate", "validate", "export", "demo",
            "bench", "assets", "motion", "dataset", "view")


def test_cli_help_lists_every_command():
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "--help"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    listed = {ln.split()[0] for ln in p.stdout.split("Commands:")[1].splitlines() if ln.strip()}
    assert set(COMMANDS) <= listed, set(COMMANDS) - listed


def test_unknown_character_is_one_line_error_through_the_cli(tmp_path, capsys):
    out = tmp_path / "o.zarr"
    assert main(["bake", "--character", "nobody", "--motion", "synth:10", "--spp", "4", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert "unknown character" in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()
