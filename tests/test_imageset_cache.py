"""load_imageset's cache of checked image-set contents (the workflow's resources/.imagesets)."""

import shutil
from pathlib import Path

import pytest

import opnav.imageset as imageset_module
from opnav.errors import InputError
from opnav.imageset import load_imageset

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def project(tmp_path):
    """A project with one shipped set (its catalogs too): config/imagesets/cruise_earth_moon.yaml."""
    (tmp_path / "config/imagesets").mkdir(parents=True)
    shutil.copy2(ROOT / "config/imagesets/cruise_earth_moon.yaml", tmp_path / "config/imagesets")
    return tmp_path / "config/imagesets/cruise_earth_moon.yaml"


def test_cached_load_equals_the_checked_one_and_skips_the_checks(project, tmp_path, monkeypatch):
    cache = tmp_path / "resources/.imagesets"
    first = load_imageset(project, cache_dir=cache)
    assert first.spec == load_imageset(project).spec and first.root == load_imageset(project).root
    assert len(list(cache.glob("cruise_earth_moon-*.json"))) == 1

    def no_check(*args, **kwargs):
        raise AssertionError("checked again although the content is unchanged")

    monkeypatch.setattr(imageset_module, "validate_imageset", no_check)
    monkeypatch.setattr(imageset_module, "check_epochs", no_check)
    again = load_imageset(project, cache_dir=cache)
    assert again.spec == first.spec and [i.id for i in again.images] == [i.id for i in first.images]


def test_changed_content_is_checked_again_and_the_stale_copy_removed(project, tmp_path):
    cache = tmp_path / "resources/.imagesets"
    load_imageset(project, cache_dir=cache)
    before = set(cache.glob("*.json"))
    text = project.read_text()
    assert '"2027-10-15T12:00:00"' in text
    project.write_text(text.replace('"2027-10-15T12:00:00"', '"2027-13-15T12:00:00"', 1))  # month 13
    with pytest.raises(InputError, match="epoch_utc"):
        load_imageset(project, cache_dir=cache)
    assert set(cache.glob("*.json")) == before  # a bad content is never cached
    project.write_text(text + "\n# edited\n")
    load_imageset(project, cache_dir=cache)
    after = set(cache.glob("*.json"))
    assert len(after) == 1 and after != before


def test_a_corrupt_cache_file_is_checked_again(project, tmp_path):
    cache = tmp_path / "resources/.imagesets"
    reference = load_imageset(project, cache_dir=cache)
    (cached,) = cache.glob("*.json")
    cached.write_text(cached.read_text()[:100])  # truncated
    assert load_imageset(project, cache_dir=cache).spec == reference.spec
    assert load_imageset(project, cache_dir=cache).spec == reference.spec


def test_scene_inputs_are_listed_without_importing_the_simulator():
    """The Snakefile lists each synthetic set's rendering inputs at every start: opnav.simulate (0.8 s) stays out."""
    import subprocess
    import sys

    code = ("import sys; from opnav.imageset import load_imageset; "
            "print(load_imageset('config/imagesets/paper_sim_image.yaml').scene_inputs); "
            "print('opnav.simulate' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.splitlines() == ["['catalogs/paper_sim/table1_centroids.csv', 'catalogs/paper_sim/table2_stars.csv', "
                                "'catalogs/paper_sim/table3_targets.csv']", "False"]
