"""`aomitsuba fit`'s choice of model: the proxy-sphere model unless told otherwise; the shape
flags of the clustered model choose it; shape flags on a model they do not shape are refused."""

from aomitsuba.cli import main
from aomitsuba.export import load_model_file


def test_fit_default_and_shape_flags(tmp_path, capsys):
    ds = tmp_path / "ds.zarr"
    assert main(["bake", "--character", "procedural", "--motion", "synth:60:0", "--frames", "::4",
                 "--spp", "4", "--out", str(ds)]) == 0
    assert main(["fit", str(ds), "--out", str(tmp_path / "a.npz")]) == 0
    assert type(load_model_file(tmp_path / "a.npz")).__name__ == "ProxyAO"
    assert main(["fit", str(ds), "--clusters", "2", "--dims", "2", "--out", str(tmp_path / "b.npz")]) == 0
    b = load_model_file(tmp_path / "b.npz")
    assert type(b).__name__ == "ClusteredAO" and b.n_clusters == 2 and b.n_dims == 2
    capsys.readouterr()
    assert main(["fit", str(ds), "--method", "proxy", "--clusters", "2", "--out", str(tmp_path / "c.npz")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--clusters" in err and "proxy" in err
    assert not (tmp_path / "c.npz").exists()
