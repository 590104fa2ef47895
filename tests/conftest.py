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


@pytest.fixture(scope="session")
def gltf_validator():
    """The Khronos validator's ``validate_glb``, installed with npm into the aomitsuba cache on
    first use (skips where node/npm or the install is unavailable, e.g. no network)."""
    import shutil

    from aomitsuba.errors import AomitsubaError
    from aomitsuba.export import validator
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node/npm not installed: cannot run the Khronos glTF validator")
    try:
        validator.ensure_validator()
    except AomitsubaError as e:  # e.g. no network on first install
        pytest.skip(f"glTF validator unavailable: {e}")
    return validator.validate_glb
