
import numpy as np
import pytest
from _export_data import fitted, fitted_body_regions

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import gltf, validator
from aomitsuba.export import quantize as qz


@pytest.fixture(scope="module")
def character():
    from aomitsuba.character import load_character
    return load_character("procedural")


@pytest.fixture(scope="module")
def model(character):
    return fitted(n_clusters=5, n_dims=5, n_vertices=character.n_vertices)


@pytest.mark.parametrize("fmt", ["f32", "f16", "u8"])
def test_round_trip_and_validator(tmp_path, character, model, gltf_validator, fmt):
    m, x, _ = model
    path = tmp_path / f"c.{fmt}.glb"
    size = gltf.save_glb(m, character, path, fmt)
    assert size == path.stat().st_size
    report = gltf_validator(path)
    assert report["issues"]["numErrors"] == 0, validator.summary(report)
    assert report["issues"]["numWarnings"] == 0, validator.summary(report)
    loaded = gltf.read_glb(path)
    expect = qz.dequantize(qz.quantize(m.coef_, m.static_mask_, fmt, prune=False))
    assert np.array_equal(loaded.coef_, expect)
    for n in ("centers_", "pca_components_", "pca_mean_", "cluster_scale_", "static_mask_"):
        assert np.array_equal(getattr(loaded, n), getattr(m, n))
    assert loaded.get_params() == m.get_params()
    assert np.allclose(loaded.predict(x[:10]), m.predict(x[:10]), atol=0.01)


def test_mesh_and_skin_reload(tmp_path, character, model):
    import pygltflib
    import trimesh
    m, _, _ = model
    path = tmp_path / "c.glb"
    gltf.save_glb(m, character, path, "u8")
    g = pygltflib.GLTF2().load_binary(str(path))
    blob = g.binary_blob()

    def read(i, dtype, width):
        acc = g.accessors[i]
        bv = g.bufferViews[acc.bufferView]
        return np.frombuffer(blob[bv.byteOffset:bv.byteOffset + bv.byteLength], dtype).reshape(acc.count, width)

    a = g.meshes[0].primitives[0].attributes
    V = character.n_vertices
    zup = character.vertices
    assert np.allclose(read(a.POSITION, np.float32, 3), np.c_[zup[:, 0], zup[:, 2], -zup[:, 1]], atol=1e-6)
    w = read(a.WEIGHTS_0, np.float32, 4)
    j = read(a.JOINTS_0, np.uint8, 4)
    assert w.shape == (V, 4) and np.allclose(w.sum(1), 1, atol=1e-6)
    # the 4 stored influences are the vertex's largest ones
    top = np.take_along_axis(character.weights, j.astype(int), 1)
    assert np.all(top[w > 0] > 0)
    ibm = read(g.skins[0].inverseBindMatrices, np.float32, 16).reshape(-1, 4, 4).transpose(0, 2, 1)
    c = np.eye(4)[[0, 2, 1, 3]] * [[1], [1], [-1], [1]]  # (x,y,z) -> (x,z,-y)
    assert np.allclose(ibm @ c @ character.skeleton.rest_matrices, np.eye(4), atol=1e-5)
    # the node hierarchy composes back to the rest frames (so the skin is the identity at rest)
    def local(n):
        from scipy.spatial.transform import Rotation
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(n.rotation).as_matrix()
        m[:3, 3] = n.translation
        return m
    world = {}
    for i in g.scenes[0].nodes:
        stack = [(i, np.eye(4))]
        while stack:
            k, parent = stack.pop()
            world[k] = parent @ local(g.nodes[k]) if g.nodes[k].mesh is None else None
            stack += [(ch, world[k]) for ch in (g.nodes[k].children or [])]
    glob = np.stack([world[i] for i in g.skins[0].joints])
    assert np.allclose(ibm @ glob, np.eye(4), atol=1e-5)
    names = [g.nodes[i].name for i in g.skins[0].joints]
    assert names == list(character.skeleton.names)
    extras = g.meshes[0].extras["aomitsuba"]
    assert extras["coefficients"]["attributes"] == [f"_AO_COEF{i}" for i in range(8)]  # 5*6=30 -> 8 VEC4
    assert extras["character"]["hash"] == character.content_hash
    # trimesh reads the mesh, Y up
    scene = trimesh.load(path, force="scene")
    mesh = scene.to_mesh() if hasattr(scene, "to_mesh") else scene.dump(concatenate=True)
    assert len(mesh.vertices) == V
    ext = character.vertices.max(0) - character.vertices.min(0)
    assert np.allclose(mesh.extents, ext[[0, 2, 1]], rtol=1e-4)


def test_errors(tmp_path, character, model):
    m, _, _ = model
    with pytest.raises(AomitsubaError, match="per-column"):
        gltf.glb_bytes(m, character, "u8", "vertex_cluster")
    small, _, _ = fitted()
    with pytest.raises(AomitsubaError, match="vertices"):
        gltf.glb_bytes(small, character)
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF" + b"\0" * 40)
    with pytest.raises(AomitsubaError, match=r"bad\.glb: not an aomitsuba glTF"):
        gltf.read_glb(bad)


@pytest.mark.parametrize("fmt", ["f32", "u8"])
def test_regional_round_trip_and_validator(tmp_path, character, gltf_validator, fmt):
    """14 body regions: the region index as _AO_REGION, every region's cluster arrays."""
    import pygltflib

    from aomitsuba.model import RegionalAO
    from aomitsuba.model.regional import PER_REGION
    m, x, _ = fitted_body_regions()
    path = tmp_path / f"r.{fmt}.glb"
    gltf.save_glb(m, character, path, fmt)
    report = gltf_validator(path)
    assert report["issues"]["numErrors"] == 0, validator.summary(report)
    assert report["issues"]["numWarnings"] == 0, validator.summary(report)
    loaded = gltf.read_glb(path)
    assert isinstance(loaded, RegionalAO) and np.array_equal(loaded.region_, m.region_)
    for n in PER_REGION:
        assert np.array_equal(getattr(loaded, "region_" + n), getattr(m, "region_" + n)), n
    expect = qz.quantized_model(m, qz.quantize(m.coef_, m.static_mask_, fmt, prune=False, region=m.region_))
    assert np.array_equal(loaded.coef_, expect.coef_)
    assert np.array_equal(loaded.predict(x[:10]), expect.predict(x[:10]))
    g = pygltflib.GLTF2().load_binary(str(path))
    extras = g.meshes[0].extras["aomitsuba"]
    assert extras["sizes"]["R"] == 14 and extras["regions"]["attribute"] == "_AO_REGION"
    assert extras["arrays"]["centers_"]["shape"] == [14, 5, x.shape[1]]
    acc = g.accessors[g.meshes[0].primitives[0].attributes._AO_REGION]
    assert (acc.componentType, acc.type, acc.count, acc.max) == (gltf.UBYTE, "SCALAR", len(m.region_), [13])


def test_one_region_has_no_region_attribute(tmp_path, character, model):
    import pygltflib
    m, _, _ = model
    gltf.save_glb(m, character, tmp_path / "c.glb", "u8")
    g = pygltflib.GLTF2().load_binary(str(tmp_path / "c.glb"))
    assert not hasattr(g.meshes[0].primitives[0].attributes, "_AO_REGION")
    assert "attribute" not in g.meshes[0].extras["aomitsuba"]["regions"]
    assert np.array_equal(gltf.read_glb(tmp_path / "c.glb").predict(model[1][:5]),
                          qz.quantized_model(m, qz.quantize(m.coef_, m.static_mask_, "u8", prune=False))
                          .predict(model[1][:5]))


def test_schema_2_file_still_loads(tmp_path, character, model):
    """A .glb as the previous writer made it (schema 2: cluster arrays without the [R] axis,
    no sizes.R, no regions entry) reads as the ClusteredAO it holds."""
    import pygltflib
    m, x, _ = model
    gltf.save_glb(m, character, tmp_path / "c.glb", "u8")
    g = pygltflib.GLTF2().load_binary(str(tmp_path / "c.glb"))
    info = g.meshes[0].extras["aomitsuba"]
    info["schema_version"] = 2
    del info["sizes"]["R"], info["regions"]
    from aomitsuba.model.state import CLUSTER_ARRAYS
    for n in CLUSTER_ARRAYS:
        assert info["arrays"][n]["shape"][0] == 1
        info["arrays"][n]["shape"] = info["arrays"][n]["shape"][1:]  # same bytes, no [R] axis
    g.save_binary(str(tmp_path / "v2.glb"))
    old = gltf.read_glb(tmp_path / "v2.glb")
    assert old.centers_.shape == m.centers_.shape
    assert np.array_equal(old.predict(x[:5]), gltf.read_glb(tmp_path / "c.glb").predict(x[:5]))
