"""The state file: atomic writes, and load errors that name the file."""

import pytest

from can_mass.core.state import MAX_STATE_BYTES, StateStore, count_of, values_of
from can_mass.errors import ConfigError, StateFileError, reading_state


def test_save_is_atomic_and_leaves_no_temporary_files(tmp_path):
    store = StateStore(tmp_path / "sub" / "state.json")
    store.save({"a": 1})
    store.save({"a": 2})
    assert store.load() == {"a": 2}
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["state.json"]


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(StateFileError, match=r"state file .*x.json is corrupt"):
        (tmp_path / "x.json").write_text("{")
        StateStore(tmp_path / "x.json").load()
    assert StateStore(tmp_path / "none.json").load() is None


def test_a_directory_as_state_path_is_refused_not_moved(tmp_path):
    with pytest.raises(ConfigError, match=r"state file .* exists and is not a regular file"):
        StateStore(tmp_path)
    assert tmp_path.is_dir()


def test_a_missing_or_mistyped_field_is_one_state_file_error():
    with (
        pytest.raises(StateFileError, match=r"^state is malformed: 'adapted'"),
        reading_state("state"),
    ):
        values_of({}, "adapted", int, 4)
    with (
        pytest.raises(StateFileError, match=r"^state is malformed: could not convert"),
        reading_state("state"),
    ):
        values_of({"mass": ["x"] * 4}, "mass", float, 4)
    with pytest.raises(StateFileError, match=r"^state field 'adapted' value 'x' is not a count"):
        values_of({"adapted": ["x"] * 4}, "adapted", int, 4)
    with pytest.raises(StateFileError, match=r"state field 'adapted' has 3 values, expected 4"):
        values_of({"adapted": [0, 0, 0]}, "adapted", int, 4)


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (bytes(range(256)) * 16, r"is not UTF-8 text \(byte 128\): not a state"),
        ('{"kind": "é"}'.encode("latin-1"), r"is not UTF-8 text \(byte 10\)"),
        (b"[" * 100_000 + b"]" * 100_000, r"is corrupt: maximum recursion depth"),
        (b'{"a": NaN}', r"is corrupt: NaN is not a number a state holds"),
        (b'{"a": "' + b"x" * (MAX_STATE_BYTES + 1) + b'"}', r"is larger than 1048576 bytes"),
    ],
)
def test_bytes_encodings_nesting_constants_and_sizes_are_state_file_errors(
    tmp_path, content, reason
):
    """Issue 11: a binary or non-UTF-8 file ended every start in a UnicodeDecodeError
    traceback; deep nesting in a RecursionError. Each is a StateFileError naming the file."""
    path = tmp_path / "s.json"
    path.write_bytes(content)
    with pytest.raises(StateFileError, match=rf"^state file {path} " + reason):
        StateStore(path).load()


@pytest.mark.parametrize("value", [-1, True, 1.0, "3", None, 2**60])
def test_a_count_is_an_int_in_range_never_converted(value):
    with pytest.raises(StateFileError, match=r"state field 'adapted' value .* is not a count"):
        values_of({"adapted": [0, 0, 0, value]}, "adapted", int, 4)
    with pytest.raises(StateFileError, match=r"state field 'x' value .* is not a count"):
        count_of(value, "x")
    assert values_of({"adapted": [0, 1, 2, 2**53]}, "adapted", int, 4) == [0, 1, 2, 2**53]
    with pytest.raises(StateFileError, match=r"state field 'adapted' is a dict, not a list"):
        values_of({"adapted": {"a": 1}}, "adapted", int, 4)


def test_temporary_files_of_unfinished_saves_are_removed_and_nothing_else(tmp_path):
    store = StateStore(tmp_path / "state.json")
    store.save({"a": 1})
    stale = [tmp_path / ".state.json.abc123.tmp", tmp_path / ".state.json.x.tmp"]
    for p in stale:
        p.write_text("{half")
    keep = [tmp_path / ".other.json.abc.tmp", tmp_path / "state.json.bad-1", tmp_path / "x.tmp"]
    for p in keep:
        p.write_text("")
    assert sorted(store.remove_stale_temporaries()) == sorted(stale)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["state.json", *(p.name for p in keep)]
    )
    assert store.load() == {"a": 1}


def test_a_symlinked_state_path_keeps_its_link_and_updates_its_target(tmp_path):
    """Issue 21: a save replaced the link by a regular file, and the target went stale."""
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "state.json"
    link = tmp_path / "state.json"
    link.symlink_to(target)  # dangling until the first save
    store = StateStore(link)
    store.save({"kind": "x", "n": 1})
    store.save({"kind": "x", "n": 2})
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert StateStore(target).load() == {"kind": "x", "n": 2} == store.load()
    (tmp_path / "real" / ".state.json.123.tmp").write_text("{")  # a save that died
    assert [p.name for p in store.remove_stale_temporaries()] == [".state.json.123.tmp"]
    target.write_text("not json")
    moved = store.set_aside()
    assert moved is not None and moved.parent == target.parent
    assert link.is_symlink() and not target.exists()
    store.save({"kind": "x", "n": 3})
    assert link.is_symlink() and StateStore(target).load() == {"kind": "x", "n": 3}
