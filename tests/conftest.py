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


@pytest.fixture(scope="session")
def three_subjects(tmp_path_factory):
    """(train, test) dataset paths of the held-out-subject experiments' tests: 96 frames of
    synthetic walk/crouch/reach on the procedural character, labelled as subjects s1..s3 by
    sequence, even frames baked to train and odd ones to test (4 spp, 2 replicates)."""
    import numpy as np

    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    from aomitsuba.motion.synth import synthesize
    d = tmp_path_factory.mktemp("three_subjects")
    character = load_character("procedural")
    m = synthesize(frames=96, seed=4, classes=("walk", "crouch", "reach"))
    m.labels = np.array([f"{c}:s{1 + int(q) % 3}" for c, q in zip(m.labels, m.sequence)])
    bake(character, [m.subset(slice(0, 96, 2))], d / "train.zarr", spp=4, replicates=2)
    bake(character, [m.subset(slice(1, 96, 2))], d / "test.zarr", spp=4, replicates=2)
    return d / "train.zarr", d / "test.zarr"
