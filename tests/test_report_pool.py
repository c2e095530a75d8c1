"""Figures drawn by worker processes are the figures drawn here, byte for byte."""

import numpy as np
import pytest

from modelgen.report import figures as F
from modelgen.report.html import FigureItem
from modelgen.report.pool import FigurePool, _Drawing, draw


def _items():
    rng = np.random.default_rng(4)
    nominal, lower = rng.normal(-1.0, 1.0, 80), rng.normal(-1.5, 1.0, 80)
    p = {"nominal": 0.8, "min": 0.6, "max": 0.9}
    return [FigureItem("a.png", "A", "", _Drawing(F.mean_cof_histogram, rng.uniform(0.3, 0.5, 50))),
            FigureItem("b.png", "B", "", _Drawing(F.stability_cdfs, "t", nominal, lower, lower + 1.0, p)),
            FigureItem("c.png", "C", "", _Drawing(F.nominal_comparison, {"x": nominal, "y": lower}))]


@pytest.mark.slow
def test_pool_draws_the_same_png_bytes_as_this_process(monkeypatch, tmp_path):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))   # an empty figure cache: drawn by the workers
    here = draw(_items())
    with FigurePool(workers=2) as pool:
        assert pool.workers == 2
        there = draw(_items(), pool)
    assert [f.name for f in there] == ["a.png", "b.png", "c.png"]
    assert [f.png for f in there] == [f.png for f in here]
    assert all(f.png.startswith(b"\x89PNG") for f in there)


def test_a_drawing_that_does_not_pickle_is_drawn_here_and_errors_propagate():
    unpicklable = FigureItem("d.png", "D", "", _Drawing(lambda: F.mean_cof_histogram([0.4, 0.41])))
    with FigurePool(workers=1) as pool:
        (out,) = draw([unpicklable], pool)
        assert out.png == F.mean_cof_histogram([0.4, 0.41])
        with pytest.raises(KeyError):
            draw([FigureItem("e.png", "E", "", _Drawing(F.stability_cdfs, "t", [1.0], [1.0], [1.0], {}))], pool)


def test_no_worker_means_drawing_here():
    pool = FigurePool(workers=0)
    assert pool.workers == 0
    assert [f.png for f in draw(_items(), pool)] == [f.png for f in draw(_items())]


def test_model_equations_are_read_back_from_the_cache_and_a_bad_entry_is_printed_again():
    from modelgen import load_model
    from modelgen.report import equations

    model = load_model("hoffmann_coulomb")
    printed = equations._symbolic_equations(model)
    assert equations.model_equations(model) == printed
    path = equations._cache_file(model)
    assert path.is_file() and equations._read(path) == printed
    path.write_text('[["a title"]]', encoding="utf-8")
    assert equations._read(path) is None
    assert equations.model_equations(model) == printed and equations._read(path) == printed


def test_a_prefetched_figure_is_taken_when_its_drawing_is_the_same_and_drawn_again_otherwise(monkeypatch, tmp_path):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    values = np.array([0.40, 0.45, 0.5])
    with FigurePool(workers=1) as pool:
        pool.prefetch([_Drawing(F.mean_cof_histogram, values)])
        assert len(pool._prefetched) == 1
        (same,) = pool.submit([_Drawing(F.mean_cof_histogram, values.copy())]).result()
        assert pool._prefetched == {}
        other = np.array([0.2, 0.45, 0.5])
        pool.prefetch([_Drawing(F.mean_cof_histogram, other)])
        other[0] = 0.3   # changed after the prefetch: the figure is drawn again from the new values
        (changed,) = pool.submit([_Drawing(F.mean_cof_histogram, other)]).result()
        assert len(pool._prefetched) == 1
    assert same == F.mean_cof_histogram([0.40, 0.45, 0.5])
    assert changed == F.mean_cof_histogram([0.3, 0.45, 0.5]) and changed != same



def test_a_figure_drawn_before_is_read_from_the_figure_cache_and_a_bad_entry_is_drawn_again(monkeypatch, tmp_path):
    from modelgen.report import figcache

    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    drawing = _Drawing(F.mean_cof_histogram, np.array([0.41, 0.44, 0.52]))
    name = figcache.key(drawing)
    assert name == figcache.key(_Drawing(F.mean_cof_histogram, np.array([0.41, 0.44, 0.52])))
    assert name != figcache.key(_Drawing(F.mean_cof_histogram, np.array([0.41, 0.44, 0.53])))
    pool = FigurePool(workers=0)
    assert not figcache.any_cached()
    (png,) = pool.submit([drawing]).result()
    assert figcache.any_cached() and figcache.get(name) == png == F.mean_cof_histogram([0.41, 0.44, 0.52])
    calls = []
    monkeypatch.setattr(_Drawing, "__call__", lambda self: calls.append(1) or b"")
    assert pool.submit([drawing]).result() == [png] and calls == []   # read back, not drawn
    (figcache.folder() / f"{name}.png").write_bytes(b"not a png")
    monkeypatch.undo()
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    assert figcache.get(name) is None
    assert pool.submit([drawing]).result() == [png] and figcache.get(name) == png


def test_a_pool_with_its_figures_cached_starts_no_worker(monkeypatch, tmp_path):
    from modelgen.report import figcache

    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    drawing = _Drawing(F.mean_cof_histogram, np.array([0.3, 0.35]))
    figcache.put(figcache.key(drawing), F.mean_cof_histogram([0.3, 0.35]))
    with FigurePool(workers=2, start=False) as pool:
        pool.start_unless_cached()
        pool.prefetch([drawing])
        assert pool.submit([drawing]).result() == [F.mean_cof_histogram([0.3, 0.35])]
        assert pool._pool is None


def test_a_matplotlibrc_is_part_of_a_figures_cache_key(monkeypatch, tmp_path):
    from modelgen.report import figcache

    drawing = _Drawing(F.mean_cof_histogram, np.array([0.3, 0.35]))
    monkeypatch.delenv("MATPLOTLIBRC", raising=False)
    figcache._versions.cache_clear()
    plain = figcache.key(drawing)
    rc = tmp_path / "matplotlibrc"
    rc.write_text("font.size: 20\n")
    monkeypatch.setenv("MATPLOTLIBRC", str(rc))
    figcache._versions.cache_clear()
    try:
        assert figcache.key(drawing) != plain
    finally:
        monkeypatch.delenv("MATPLOTLIBRC")
        figcache._versions.cache_clear()
    assert figcache.key(drawing) == plain
