"""SSP files: read/write round trip, packing, XSD validation, annotations, name resolution.

These tests need no FMU, except the one reading our package back with FMPy's reader.
"""
from __future__ import annotations

import dataclasses
import math
import zipfile

import pytest

from cosim import SSPError
from cosim import ssp as S

OTHER_ANNOTATION = '<x:Layout xmlns:x="urn:example:layout" zoom="2"><x:Note text="kept verbatim"/></x:Layout>'


def _structure() -> S.SystemStructure:
    inline = S.ParameterSet("inline", [S.Parameter("k", "Real", -2.5), S.Parameter("n", "Integer", 3),
                                       S.Parameter("on", "Boolean", True), S.Parameter("mode", "String", "linear")])
    filed = S.ParameterSet("filed", [S.Parameter("bias", "Real", 1e-3, unit="m")])
    plant = S.Component("plant", "resources/plant.fmu",
                        connectors=[S.Connector("u", "input", "Real", "N"), S.Connector("x", "output", "Real", "m"),
                                    S.Connector("n", "parameter", "Integer")],
                        parameter_bindings=[S.ParameterBinding(source="resources/plant.ssv", parameter_set=filed),
                                            S.ParameterBinding(parameter_set=inline, prefix="")],
                        annotations=[S.Annotation("org.example.layout", OTHER_ANNOTATION)])
    ctrl = S.Component("controller", "resources/controller.fmu",
                       connectors=[S.Connector("y", "input", "Real", "mm"), S.Connector("f", "output", "Real", "N")])
    connections = [S.Connection("plant", "x", "controller", "y", transformation=S.LinearTransformation(1000.0, 0.0)),
                   S.Connection("controller", "f", "plant", "u", suppress_unit_conversion=True),
                   S.Connection(None, "drive", "controller", "y")]
    system = S.System("loop", components=[plant, ctrl], connectors=[S.Connector("drive", "input", "Real", "mm")],
                      connections=connections,
                      parameter_bindings=[S.ParameterBinding(prefix="controller.",
                                                             parameter_set=S.ParameterSet("sys", []))])
    ann = S.step_size_annotations(5e-4, "gauss-seidel", ["plant", "controller"])
    system.annotations = ann["system"]
    units = [S.Unit("m", m=1), S.Unit("mm", m=1, factor=1e-3), S.Unit("N", kg=1, m=1, s=-2)]
    de = S.DefaultExperiment(0.0, 10.0, annotations=ann["default_experiment"])
    return S.SystemStructure("loop", system, units=units, default_experiment=de, generation_tool="tests")


def _strip_origin(obj):
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if f.name == "origin" and not isinstance(obj, S.ParameterAssignment):
                object.__setattr__(obj, "origin", None)
            else:
                _strip_origin(getattr(obj, f.name))
    elif isinstance(obj, list):
        for x in obj:
            _strip_origin(x)
    return obj


@pytest.fixture
def package(tmp_path):
    s = _structure()
    folder = tmp_path / "pkg"
    S.write_ssd(s, folder / "SystemStructure.ssd")
    S.write_ssv(s.system.components[0].parameter_bindings[0].parameter_set, folder / "resources" / "plant.ssv")
    for name in ("plant", "controller"):
        (folder / "resources" / f"{name}.fmu").write_bytes(b"not really an FMU")
    return s, folder


class TestRoundTrip:
    def test_ssd_read_back_equals_written(self, package):
        original, folder = package
        read = S.read_ssd(folder)
        assert _strip_origin(read) == _strip_origin(original)

    def test_second_write_is_identical(self, package, tmp_path):
        _, folder = package
        first = (folder / "SystemStructure.ssd").read_bytes()
        assert S.ssd_to_bytes(S.read_ssd(folder)) == first

    def test_foreign_annotations_kept_verbatim(self, package):
        _, folder = package
        read = S.read_ssd(folder)
        assert read.system.components[0].annotations == [S.Annotation("org.example.layout", OTHER_ANNOTATION)]

    def test_ssv_all_types(self, tmp_path):
        ps = S.ParameterSet("all", [S.Parameter("r", "Real", 0.1), S.Parameter("big", "Real", -math.inf),
                                    S.Parameter("i", "Integer", -7), S.Parameter("b", "Boolean", False),
                                    S.Parameter("s", "String", "a <b> & 'c'"),
                                    S.Parameter("u", "Real", 1.5, unit="N.m")],
                            units=[S.Unit("N.m", kg=1, m=2, s=-2)])
        path = S.write_ssv(ps, tmp_path / "all.ssv")
        assert S.validate_ssv(path) == []
        assert _strip_origin(S.read_ssv(path)) == ps

    @pytest.mark.parametrize("how", ["folder", "ssd-file", "archive"])
    def test_folder_ssd_and_archive_read_alike(self, package, tmp_path, how):
        original, folder = package
        src = {"folder": folder, "ssd-file": folder / "SystemStructure.ssd",
               "archive": S.pack_ssp(tmp_path / "pkg.ssp", folder)}[how]
        assert _strip_origin(S.read_ssd(src)) == _strip_origin(original)


class TestSettings:
    def test_our_annotation(self, package):
        _, folder = package
        st = S.read_ssd(folder).settings
        assert (st.step_size, st.scheme, st.order, st.step_size_source) == (
            5e-4, "gauss-seidel", ["plant", "controller"], S.COSIM_ANNOTATION_TYPE)

    @pytest.mark.parametrize("keep, source", [
        pytest.param("com.opensimulationplatform", "com.opensimulationplatform", id="osp"),
        pytest.param("org.openmodelica", "org.openmodelica", id="omsimulator"),
    ])
    def test_foreign_step_size_fallback(self, keep, source):
        s = _structure()
        s.default_experiment.annotations = [a for a in s.default_experiment.annotations if a.type == keep]
        s.system.annotations = [a for a in s.system.annotations if a.type == keep]
        st = s.settings
        assert st.step_size == 5e-4 and st.step_size_source == source and st.order is None


class TestValidation:
    def test_written_ssd_is_valid(self, package):
        _, folder = package
        assert S.validate_ssd(folder / "SystemStructure.ssd") == []
        assert S.validate_ssp(folder) == []

    def test_broken_ssd_reported(self, package):
        _, folder = package
        text = (folder / "SystemStructure.ssd").read_text()
        broken = text.replace('kind="input"', 'kind="sideways"', 1).replace('<ssd:System name="loop"', "<ssd:System", 1)
        problems = S.validate_ssd(broken.encode(), origin="broken.ssd")
        assert any("sideways" in p and "kind" in p for p in problems)
        assert any("name" in p and "ssd:System" in p for p in problems)
        assert all(p.startswith("broken.ssd, line ") for p in problems)

    def test_broken_inline_set_reported(self, package):
        _, folder = package
        text = (folder / "SystemStructure.ssd").read_text().replace('value="-2.5"', 'value="minus two"')
        problems = S.validate_ssd(text.encode(), origin="x.ssd")
        assert any("inline parameter set" in p and "minus two" in p for p in problems)

    def test_broken_ssv_reported(self, tmp_path):
        path = S.write_ssv(S.ParameterSet("p", [S.Parameter("a", "Real", 1.0)]), tmp_path / "p.ssv")
        path.write_text(path.read_text().replace('value="1.0"', 'value="one"'))
        (problem,) = S.validate_ssv(path)
        assert "line" in problem and "'one' is not a valid value" in problem and "xs:double" in problem

    def test_package_references_checked(self, package):
        _, folder = package
        (folder / "resources" / "controller.fmu").unlink()
        s = S.read_ssd(folder)
        s.system.connections.append(S.Connection("plant", "nope", "controller", "y"))
        S.write_ssd(s, folder / "SystemStructure.ssd")
        problems = S.validate_ssp(folder)
        assert any("'resources/controller.fmu' is not in the package" in p for p in problems)
        assert any("component 'plant' declares no connector 'nope'" in p for p in problems)

    def test_ssp2_documents_as_tools_write_them(self, package):
        """version="2.0" on the SSD and its inline sets (OMSimulator's SSP 2.0): valid with the version read
        as 1.0; whatever else is not SSP 1.0 is still reported; a 3.0 is not waved through."""
        _, folder = package
        text = (folder / "SystemStructure.ssd").read_text()
        assert 'version="1.0"' in text and "<ssv:ParameterSet" in text
        v2 = text.replace('version="1.0"', 'version="2.0"')
        assert v2.count('version="2.0"') >= 2
        assert S.validate_ssd(v2.encode(), origin="v2.ssd") == []
        broken = v2.replace('kind="input"', 'kind="sideways"', 1)
        assert any("sideways" in p for p in S.validate_ssd(broken.encode(), origin="v2.ssd"))
        v3 = text.replace('version="1.0"', 'version="3.0"', 1)
        assert any("'3.0'" in p for p in S.validate_ssd(v3.encode(), origin="v3.ssd"))

    def test_not_well_formed(self):
        (problem,) = S.validate_ssd(b"<ssd:SystemStructureDescription", origin="bad.ssd")
        assert problem.startswith("bad.ssd, line 1: not well-formed")


class TestPacking:
    def test_layout_of_the_archive(self, package, tmp_path):
        _, folder = package
        ssp = S.pack_ssp(tmp_path / "out" / "pkg.ssp", folder)
        with zipfile.ZipFile(ssp) as zf:
            names = zf.namelist()
        assert names[0] == "SystemStructure.ssd"
        assert set(names) == {"SystemStructure.ssd", "resources/plant.fmu", "resources/controller.fmu",
                              "resources/plant.ssv"}

    def test_extra_files_and_missing_references(self, package, tmp_path):
        _, folder = package
        (folder / "resources" / "plant.fmu").unlink()
        with pytest.raises(SSPError, match=r"source of component 'plant' 'resources/plant.fmu' is not in the archive"):
            S.pack_ssp(tmp_path / "a.ssp", folder)
        ssp = S.pack_ssp(tmp_path / "b.ssp", folder, files={"resources/plant.fmu": b"built elsewhere"})
        assert S.SSPPackage(ssp).read_bytes("resources/plant.fmu") == b"built elsewhere"

    def test_members_may_not_leave_the_package(self, package, tmp_path):
        _, folder = package
        with pytest.raises(SSPError, match="outside the package"):
            S.pack_ssp(tmp_path / "c.ssp", folder, files={"../evil.txt": b""})

    def test_needs_a_system_structure(self, tmp_path):
        (tmp_path / "empty").mkdir()
        with pytest.raises(SSPError, match="SystemStructure.ssd"):
            S.pack_ssp(tmp_path / "d.ssp", tmp_path / "empty")


class TestUnsupported:
    @pytest.mark.parametrize("inner, element", [
        pytest.param('<ssd:Elements><ssd:SignalDictionaryReference name="d" dictionary="x"/></ssd:Elements>',
                     "ssd:SignalDictionaryReference", id="unknown-signal-dictionary"),
        pytest.param('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterMapping type="text/csv" '
                     'source="m.csv"/></ssd:ParameterBinding></ssd:ParameterBindings>', "ssd:ParameterMapping",
                     id="parameter-mapping-of-another-type"),
    ])
    def test_refused_with_file_element_and_line(self, tmp_path, inner, element):
        ssd = ('<?xml version="1.0"?>\n<ssd:SystemStructureDescription xmlns:ssd="%s" xmlns:ssc="%s" version="1.0" '
               'name="x">\n<ssd:System name="top">%s</ssd:System>\n</ssd:SystemStructureDescription>'
               % (S.NS["ssd"], S.NS["ssc"], inner))
        (tmp_path / "SystemStructure.ssd").write_text(ssd)
        with pytest.raises(SSPError) as e:
            S.read_ssd(tmp_path)
        assert e.value.element == element and e.value.line == 3 and "SystemStructure.ssd" in str(e.value)


class TestNames:
    @pytest.mark.parametrize("name, components, expected", [
        pytest.param("plant.leg.force[1]", ["plant", "pl"], ("plant", "leg.force[1]"), id="dots-in-variable"),
        pytest.param("a.b.c", ["a", "a.b"], ("a.b", "c"), id="longest-component"),
        pytest.param("drive", ["plant"], (None, "drive"), id="system-connector"),
    ])
    def test_split_hierarchical_name(self, name, components, expected):
        assert S.split_hierarchical_name(name, components) == expected

    def test_binding_order_and_prefix(self):
        comp = S.Component("c", "c.fmu", parameter_bindings=[
            S.ParameterBinding(parameter_set=S.ParameterSet("1", [S.Parameter("k", "Real", 1.0)])),
            S.ParameterBinding(prefix="sub.", parameter_set=S.ParameterSet("2", [S.Parameter("k", "Real", 2.0)]))])
        system = S.System("s", components=[comp], parameter_bindings=[
            S.ParameterBinding(prefix="c.", parameter_set=S.ParameterSet("3", [S.Parameter("k", "Real", 3.0)]))])
        got = [(a.component, a.variable, a.value) for a in S.binding_assignments(S.SystemStructure("s", system))]
        assert got == [("c", "k", 1.0), ("c", "sub.k", 2.0), ("c", "k", 3.0)]  # system level last: it wins


@pytest.mark.fmu
def test_fmpy_reads_our_package(make_ssp, fmus):
    from fmpy.ssp.ssd import find_components, read_ssd as fmpy_read_ssd

    ssp = make_ssp({"src": fmus["source"], "gain": fmus["gain"]}, [("src.y", "gain.u")], step_size=5e-4)
    ssd = fmpy_read_ssd(str(ssp))  # validates against the XSD itself
    assert [c.name for c in find_components(ssd.system)] == ["src", "gain"]


def test_packing_the_same_contents_again_writes_nothing(tmp_path):
    """The archive's comment holds the digest of its members: the same members leave the archive as
    it is (same inode and time), other contents, or an archive packed by another tool, are packed."""
    from cosim.ssp.pack import packed_digest

    ssd = S.ssd_to_bytes(S.SystemStructure(name="s", system=S.System(name="top")))
    out = tmp_path / "s.ssp"
    S.pack_ssp(out, files={"SystemStructure.ssd": ssd, "resources/a.ssv": b"<x/>"})
    digest, stamp = packed_digest(out), (out.stat().st_ino, out.stat().st_mtime_ns)
    assert digest is not None and len(digest) == 64
    S.pack_ssp(out, files={"SystemStructure.ssd": ssd, "resources/a.ssv": b"<x/>"})
    assert (out.stat().st_ino, out.stat().st_mtime_ns) == stamp
    S.pack_ssp(out, files={"SystemStructure.ssd": ssd, "resources/a.ssv": b"<y/>"})
    assert packed_digest(out) not in (None, digest) and out.stat().st_ino != stamp[0]
    with zipfile.ZipFile(out, "a") as z:  # as another tool leaves it: no digest
        z.comment = b""
    assert packed_digest(out) is None
    S.pack_ssp(out, files={"SystemStructure.ssd": ssd, "resources/a.ssv": b"<y/>"})
    assert packed_digest(out) is not None
