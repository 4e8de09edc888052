"""`rmib keys`: the case file's keys, read from rmib.config's models (rmib.keys)."""

import subprocess
import sys
import tomllib
from importlib import resources

import pytest

from rmib.config import CaseError, preset_names
from rmib.keys import all_keys, find, section_names, type_text


def _dotted(data: dict, prefix: str = "") -> set[str]:
    """The dotted keys a case file sets; a list section's items share one name (structure.radius). A preset's
    [quick] table holds `--set` keys ("mesh.spacing" = 3.0): they count as the keys they set."""
    out = set()
    if not prefix:
        data = {**data, **data.get("quick", {})}
        data.pop("quick", None)
    for key, value in data.items():
        name = prefix + key
        out.add(name)
        items = value if isinstance(value, list) and value and all(isinstance(v, dict) for v in value) else \
            [value] if isinstance(value, dict) else []
        for item in items:
            out |= _dotted(item, name + ".")
    return out


def test_every_key_has_a_description():
    missing = [k.name for k in all_keys() if not k.description.strip()]
    assert not missing, missing


@pytest.mark.parametrize("preset", preset_names())
def test_every_key_of_the_presets_is_listed(preset):
    data = tomllib.loads((resources.files("rmib.cases") / f"{preset}.toml").read_text())
    listed = {k.name for k in all_keys()}
    assert _dotted(data) - listed == set()


def test_a_key_reads_its_type_bounds_and_default():
    (thickness,) = find("ice.thickness")
    assert (thickness.type, thickness.default) == ("float (> 0)", "0.3") and "[m]" in thickness.description
    (ratio,) = find("ice.poisson_ratio")
    assert ratio.type == "float (> -1, < 0.5)" and ratio.default == "0.33"
    (dt,) = find("run.dt")
    assert dt.type == "float (> 0) | 'auto'" and dt.default == '"auto"'
    (exposures,) = find("run.extreme_load_exposures")
    assert exposures.type == "list of float (> 0) (at most 8 items)" and exposures.default == "[600, 3600]"
    (p0,) = [k for k in find("mesh.refine") if k.name.endswith(".p0")]
    assert (p0.type, p0.default, p0.kind) == ("[x, y]", "required", "band")
    assert type_text(tuple[int, str]) == "[int, str]"


def test_a_section_of_several_kinds_lists_each():
    kinds = {k.kind for k in find("mesh.refine")}
    assert kinds == {"band", "disk"}
    assert {k.name for k in find("mesh.refine") if k.kind == "disk"} >= {"mesh.refine.center", "mesh.refine.radius"}


def test_sections_and_their_errors():
    assert section_names() == ["bond", "contact", "hold", "ice", "load", "mesh", "run", "structure", "water", "wind"]
    assert "dynamics" in section_names("structure") and "waves" in section_names("water")
    with pytest.raises(CaseError, match=r"keys 'ice.thick': no key 'thick' in ice; allowed: thickness, density"):
        find("ice.thick")
    with pytest.raises(CaseError, match=r"keys 'foo.bar': the top level has no section 'foo'; sections there: bond"):
        find("foo.bar")


def test_cli_lists_a_section_and_refuses_an_unknown_one():
    run = lambda *a: subprocess.run([sys.executable, "-m", "rmib.cli", "keys", *a], capture_output=True, text=True)  # noqa: E731
    ok = run("structure.dynamics")
    assert ok.returncode == 0, ok.stderr
    assert "[structure.dynamics]" in ok.stdout and "bollard_pull" in ok.stdout and "[kg]" in ok.stdout
    flat = run("water", "--all")
    assert flat.returncode == 0 and "water.wave_spectrum.significant_height" in flat.stdout
    bad = run("structure.dynamic")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "sections there" not in bad.stderr
    assert "no key 'dynamic' in structure; allowed:" in bad.stderr
