"""`cosim validate` on FMI 3.0 FMUs (fmu_build.validate3): the shipped ones pass, and FMUs
broken in ways an importer would meet are reported, one line per problem."""

from __future__ import annotations

import zipfile

import pytest

from fmu_build.validate import validate_fmu


@pytest.mark.parametrize("name", ["SphericalPendulumRobot", "Supervisor", "CascadeStabilizer"])
def test_the_shipped_fmi3_fmus_pass(fmu3, name):
    assert validate_fmu(fmu3(name)) == []


def _rewritten(src, dst, edit) -> None:
    """A copy of the FMU ``src`` with ``edit(name, bytes) -> bytes | None`` applied to each
    member (None: the member is left out)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = edit(info.filename, zin.read(info))
            if data is not None:
                zout.writestr(info, data)


def test_a_wrong_instantiation_token_is_reported(fmu3, tmp_path):
    bad = tmp_path / "Supervisor.fmu"

    def edit(name, data):  # the binary checks the token it was built with
        if name == "modelDescription.xml":
            return data.replace(b'instantiationToken="{', b'instantiationToken="{0')
        return data

    _rewritten(fmu3("Supervisor"), bad, edit)
    problems = validate_fmu(bad)
    assert problems and all(p.startswith("CS: fmi3Instantiate failed") for p in problems)


def test_a_missing_binary_is_reported(fmu3, tmp_path):
    bad = tmp_path / "Supervisor.fmu"
    _rewritten(fmu3("Supervisor"), bad, lambda name, data: None if name.startswith("binaries/") else data)
    problems = validate_fmu(bad)
    assert len(problems) == 1 and "binar" in problems[0].lower(), problems
