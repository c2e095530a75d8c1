"""The xdist workers' shares of the bytecode caches (conftest.pytest_configure): the shares
cover every file once, and what a worker writes for a test module is the assertion-rewritten
code pytest itself reads back (and a changed source is rewritten again, not read stale)."""

from _pytest.assertion import rewrite

from conftest import _rewrite_test_modules, _share


def test_the_shares_cover_every_file_once_and_are_of_one_size(tmp_path):
    files = []
    for i, size in enumerate([900, 10, 500, 480, 30, 20, 7]):
        files.append(tmp_path / f"f{i}.py")
        files[-1].write_text("#" * size)
    shares = [_share(files, i, 2) for i in range(2)]
    assert sorted(shares[0] + shares[1]) == sorted(files) and not set(shares[0]) & set(shares[1])
    sizes = [sum(f.stat().st_size for f in share) for share in shares]
    assert sizes == [900 + 480 + 20 + 7, 500 + 30 + 10]


def test_a_rewritten_module_is_what_pytest_reads_and_a_changed_one_is_not_read_stale(tmp_path, pytestconfig):
    source = tmp_path / "test_planted.py"
    source.write_text("def test_x():\n    a = 1\n    assert a == 2\n")
    _rewrite_test_modules(pytestconfig, [source])
    pyc = tmp_path / "__pycache__" / ("test_planted" + rewrite.PYC_TAIL)
    code = rewrite._read_pyc(source, pyc)
    assert code is not None
    inner = next(c for c in code.co_consts if hasattr(c, "co_name") and c.co_name == "test_x")
    assert any(name.startswith("@py_assert") for name in inner.co_varnames)    # the assert was rewritten
    source.write_text("def test_x():\n    assert 3 == 4\n\n")                      # another size: stale
    assert rewrite._read_pyc(source, pyc) is None
