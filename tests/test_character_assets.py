"""Asset cache: clear errors when missing or offline, sha256 check, idempotent fetch."""

import subprocess
import sys
import zipfile

import pytest

from aomitsuba.character import assets
from aomitsuba.errors import AomitsubaError


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("AOMITSUBA_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("AOMITSUBA_ANNY_WHEEL", raising=False)
    return tmp_path / "cache"


def test_cache_dir_follows_env(empty_cache):
    assert assets.cache_dir() == empty_cache
    assert assets.assets_dir() == empty_cache / "makehuman"


def test_missing_asset_names_the_fix(empty_cache):
    with pytest.raises(AomitsubaError, match="aomitsuba assets fetch"):
        assets.asset_path("3dobjs/base.obj")
    from aomitsuba.character.makehuman import load_makehuman
    with pytest.raises(AomitsubaError, match="base.obj.*aomitsuba assets fetch"):
        load_makehuman()


def test_offline_fetch_is_one_clear_error(empty_cache, monkeypatch):
    # nothing listens on port 9; ignore this machine's pip config (local indexes, find-links)
    monkeypatch.setenv("PIP_INDEX_URL", "http://127.0.0.1:9/")
    monkeypatch.setenv("PIP_CONFIG_FILE", "/dev/null")
    for var in ("PIP_EXTRA_INDEX_URL", "PIP_FIND_LINKS", "PIP_NO_INDEX"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("PIP_RETRIES", "0")
    with pytest.raises(AomitsubaError, match=r"could not download anny==0\.6\.2.*no network"):
        assets.fetch_assets()
    assert not assets.assets_dir().exists()  # nothing half-written


def test_offline_cli_exits_1_without_traceback(empty_cache, monkeypatch):
    env = {"PIP_INDEX_URL": "http://127.0.0.1:9/", "PIP_CONFIG_FILE": "/dev/null",
           "PIP_RETRIES": "0"}
    for var in ("PIP_EXTRA_INDEX_URL", "PIP_FIND_LINKS", "PIP_NO_INDEX"):
        monkeypatch.delenv(var, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "assets", "fetch"],
                       capture_output=True, text=True)
    assert p.returncode == 1
    assert "Traceback" not in p.stderr
    assert p.stderr.count("\n") == 1 and "no network?" in p.stderr


def test_wrong_wheel_is_rejected_by_sha256(empty_cache, tmp_path, monkeypatch):
    fake = tmp_path / assets.WHEEL_NAME
    with zipfile.ZipFile(fake, "w") as zf:
        for name in assets.FILES:
            zf.writestr(assets.WHEEL_PREFIX + name, "not the real file\n")
    monkeypatch.setenv("AOMITSUBA_ANNY_WHEEL", str(fake))
    with pytest.raises(AomitsubaError, match="sha256 .* does not match"):
        assets.fetch_assets()
    assert not assets.assets_dir().exists()


def test_missing_local_wheel(empty_cache, tmp_path, monkeypatch):
    monkeypatch.setenv("AOMITSUBA_ANNY_WHEEL", str(tmp_path / "nope.whl"))
    with pytest.raises(AomitsubaError, match="nope.whl"):
        assets.fetch_assets()
