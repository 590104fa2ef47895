import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def makehuman():
    """The MakeHuman character (fetched once); skips where its assets cannot be had."""
    from aomitsuba.character import assets
    from aomitsuba.character.makehuman import load_makehuman
    from aomitsuba.errors import AomitsubaError
    try:
        assets.fetch_assets()
    except AomitsubaError as e:  # no cache and no network
        pytest.skip(f"MakeHuman assets unavailable: {e}")
    return load_makehuman()
